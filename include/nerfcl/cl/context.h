// One OpenCL device opened for work: context, in-order queue, and its program cache.
#pragma once

#include <algorithm>
#include <map>
#include <memory>
#include <string>

#include "nerfcl/cl/check.h"
#include "nerfcl/cl/device.h"
#include "nerfcl/cl/program.h"

namespace nerfcl {

template <typename T>
class DeviceBuffer;

// Global/local size of a 1-D launch. global is rounded up to a multiple of local, so kernels
// bounds-check their element count; local = 0 lets the driver choose.
struct Launch1D {
  std::size_t global = 0;
  std::size_t local = 0;
};

class Context {
 public:
  explicit Context(const DeviceInfo& device);
  // Opens the device chosen by select_device(selector).
  static std::unique_ptr<Context> open(const std::string& selector = "");

  // Releases the GEMM state held for this context (cl/gemm.h) before the context itself: left to the
  // process's static destruction, CLBlast's caches and the GEMM workspace would release their OpenCL
  // objects after the implementation may have torn down its own (Oclgrind then corrupts the heap at exit).
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  const DeviceInfo& info() const { return info_; }
  const cl::Context& context() const { return context_; }
  const cl::Device& device() const { return device_; }
  cl::CommandQueue& queue() { return queue_; }
  cl_command_queue raw_queue() const { return queue_(); }
  ProgramCache& programs() { return programs_; }

  cl::Kernel& kernel(const std::string& file, const std::string& entry, const Defines& defines = {}) {
    return programs_.kernel(file, entry, defines);
  }

  // Sets every argument of kernel (DeviceBuffer<T> or trivially copyable scalars) and enqueues it.
  template <typename... Args>
  void run(cl::Kernel& kernel, Launch1D launch, const Args&... args);

  // Work-group size used by nerfcl's element-wise kernels on this device (64 on GPUs; larger on
  // CPUs, where PoCL runs a work-group as one loop and small groups cost scheduling overhead).
  std::size_t default_local_size() const { return info_.is_cpu() ? 256 : 64; }
  // The work-group size of a kernel written for fixed groups (reqd_work_group_size, a tree in local
  // memory): the largest power of two <= preferred that the device allows.
  std::size_t group_size_for(std::size_t preferred) const;

  void finish();

  // The tally of device memory held by nerfcl's buffers (CLBlast's scratch aside). reserve throws
  // DeviceMemoryError naming the buffer, its size and the limit when bytes exceed the device's largest
  // allocation or would take the tally past its global memory; return gives them back.
  void reserve_device_memory(const std::string& buffer, std::size_t bytes);
  void return_device_memory(std::size_t bytes) noexcept { allocated_bytes_ -= std::min(bytes, allocated_bytes_); }
  std::size_t allocated_device_memory() const { return allocated_bytes_; }

 private:
  std::size_t allocated_bytes_ = 0;
  // Per kernel: CL_KERNEL_WORK_GROUP_SIZE and CL_KERNEL_COMPILE_WORK_GROUP_SIZE[0] (0: none required).
  struct KernelLimits {
    std::size_t max_group = 0, required_group = 0;
  };
  std::map<cl_kernel, KernelLimits> kernel_limits_;
  const KernelLimits& kernel_limits(const cl::Kernel& kernel);
  DeviceInfo info_;
  cl::Device device_;
  cl::Context context_;
  cl::CommandQueue queue_;
  ProgramCache programs_;

  template <typename T>
  void set_arg(cl::Kernel& kernel, cl_uint index, const T& value);
  template <typename T>
  void set_arg(cl::Kernel& kernel, cl_uint index, const DeviceBuffer<T>& buffer);
  template <typename T>
  void set_arg(cl::Kernel& kernel, cl_uint index, DeviceBuffer<T>& buffer) {
    set_arg(kernel, index, static_cast<const DeviceBuffer<T>&>(buffer));
  }
  void enqueue(cl::Kernel& kernel, Launch1D launch);
};

// The kernel's function name, for error messages.
std::string kernel_name(const cl::Kernel& kernel);

}  // namespace nerfcl

#include "nerfcl/cl/buffer.h"

namespace nerfcl {

template <typename T>
void Context::set_arg(cl::Kernel& kernel, cl_uint index, const T& value) {
  static_assert(std::is_trivially_copyable<T>::value, "kernel scalars must be trivially copyable");
  NERFCL_CL_CHECK_CTX(kernel.setArg(index, sizeof(T), &value),
                      "kernel " + kernel_name(kernel) + " argument " + std::to_string(index));
}

template <typename T>
void Context::set_arg(cl::Kernel& kernel, cl_uint index, const DeviceBuffer<T>& buffer) {
  const cl_mem mem = buffer.raw();
  NERFCL_CL_CHECK_CTX(
      kernel.setArg(index, sizeof(cl_mem), &mem),
      "kernel " + kernel_name(kernel) + " argument " + std::to_string(index) + " (buffer '" + buffer.name() + "')");
}

template <typename... Args>
void Context::run(cl::Kernel& kernel, Launch1D launch, const Args&... args) {
  cl_uint index = 0;
  (set_arg(kernel, index++, args), ...);
  enqueue(kernel, launch);
}

}  // namespace nerfcl
