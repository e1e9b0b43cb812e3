// Opening a device: context, queue, program cache; and the common launch path.
#include "nerfcl/cl/context.h"

#include <array>

#include "nerfcl/cl/gemm.h"

namespace nerfcl {

std::string kernel_name(const cl::Kernel& kernel) {
  std::string name;
  if (kernel.getInfo(CL_KERNEL_FUNCTION_NAME, &name) != CL_SUCCESS) return "<unknown kernel>";
  while (!name.empty() && name.back() == '\0') name.pop_back();
  return name;
}

namespace {
cl::Context make_context(const DeviceInfo& info) {
  cl_int status = CL_SUCCESS;
  cl_context_properties properties[] = {CL_CONTEXT_PLATFORM, reinterpret_cast<cl_context_properties>(info.platform), 0};
  cl::Context context(cl::Device(info.device, true), properties, nullptr, nullptr, &status);
  NERFCL_CL_CHECK_CTX(status, "creating a context on " + info.device_name);
  return context;
}

cl::CommandQueue make_queue(const cl::Context& context, const DeviceInfo& info) {
  cl_int status = CL_SUCCESS;
  // In-order and with profiling, so benchmarks can read kernel times from events.
  cl::CommandQueue queue(context, cl::Device(info.device, true), CL_QUEUE_PROFILING_ENABLE, &status);
  NERFCL_CL_CHECK_CTX(status, "creating a command queue on " + info.device_name);
  return queue;
}
}  // namespace

Context::~Context() { gemm_release_context(*this); }

Context::Context(const DeviceInfo& device)
    : info_(device),
      device_(device.device, true),
      context_(make_context(device)),
      queue_(make_queue(context_, device)),
      programs_(context_, device_) {}

std::unique_ptr<Context> Context::open(const std::string& selector) {
  return std::make_unique<Context>(select_device(selector));
}

std::size_t Context::group_size_for(std::size_t preferred) const {
  std::size_t size = 1;
  while (size * 2 <= std::min(preferred, info_.max_work_group)) size *= 2;
  return size;
}

const Context::KernelLimits& Context::kernel_limits(const cl::Kernel& kernel) {
  auto found = kernel_limits_.find(kernel());
  if (found != kernel_limits_.end()) return found->second;
  KernelLimits limits;
  NERFCL_CL_CHECK_CTX(kernel.getWorkGroupInfo(device_, CL_KERNEL_WORK_GROUP_SIZE, &limits.max_group),
                      "querying the work-group size of " + kernel_name(kernel));
  std::array<std::size_t, 3> required{};
  if (kernel.getWorkGroupInfo(device_, CL_KERNEL_COMPILE_WORK_GROUP_SIZE, &required) == CL_SUCCESS)
    limits.required_group = required[0];
  return kernel_limits_.emplace(kernel(), limits).first->second;
}

void Context::enqueue(cl::Kernel& kernel, Launch1D launch) {
  if (launch.global == 0) return;  // nothing to do; OpenCL rejects empty ranges
  std::size_t local = launch.local;
  // The kernel's own limit (registers, local memory) can be below the device's. Element-wise kernels
  // take a smaller group (they bounds-check their count); a kernel compiled for a fixed group cannot.
  const KernelLimits& limits = kernel_limits(kernel);
  const std::size_t allowed = std::min(info_.max_work_group, limits.max_group);
  if (limits.required_group > 0 && (local != limits.required_group || local > allowed))
    throw Error(kernel_name(kernel) + " is compiled for work-groups of " + std::to_string(limits.required_group) +
                " items; launched with " + std::to_string(local) + " on " + info_.device_name + ", which allows " +
                std::to_string(allowed) + " for it");
  if (local > allowed) local = allowed;
  std::size_t global = launch.global;
  if (local > 0) global = (global + local - 1) / local * local;
  const cl::NDRange local_range = local > 0 ? cl::NDRange(local) : cl::NullRange;
  NERFCL_CL_CHECK_CTX(queue_.enqueueNDRangeKernel(kernel, cl::NullRange, cl::NDRange(global), local_range),
                      "launching " + kernel_name(kernel) + " with global " + std::to_string(global) + ", local " +
                          std::to_string(local));
}

void Context::finish() { NERFCL_CL_CHECK(queue_.finish()); }

void Context::reserve_device_memory(const std::string& buffer, std::size_t bytes) {
  auto mib = [](std::uint64_t b) { return std::to_string((b + (1u << 20) - 1) >> 20) + " MiB"; };
  if (bytes > info_.max_allocation)
    throw DeviceMemoryError("buffer '" + buffer + "' needs " + mib(bytes) + ", more than " + info_.device_name +
                            " allocates at once (" + mib(info_.max_allocation) + ", CL_DEVICE_MAX_MEM_ALLOC_SIZE)");
  if (allocated_bytes_ + bytes > info_.global_memory)
    throw DeviceMemoryError("buffer '" + buffer + "' needs " + mib(bytes) + " beyond the " + mib(allocated_bytes_) +
                            " already held, more than " + info_.device_name + "'s " + mib(info_.global_memory) +
                            " of global memory");
  allocated_bytes_ += bytes;
}

}  // namespace nerfcl
