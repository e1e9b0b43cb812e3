// Opening a device: context, queue, program cache; and the common launch path.
#include "nerfcl/cl/context.h"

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
  cl_context_properties properties[] = {CL_CONTEXT_PLATFORM, reinterpret_cast<cl_context_properties>(info.platform),
                                        0};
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

Context::Context(const DeviceInfo& device)
    : info_(device),
      device_(device.device, true),
      context_(make_context(device)),
      queue_(make_queue(context_, device)),
      programs_(context_, device_) {}

std::unique_ptr<Context> Context::open(const std::string& selector) {
  return std::make_unique<Context>(select_device(selector));
}

void Context::enqueue(cl::Kernel& kernel, Launch1D launch) {
  if (launch.global == 0) return;  // nothing to do; OpenCL rejects empty ranges
  std::size_t local = launch.local;
  if (local > info_.max_work_group) local = info_.max_work_group;
  std::size_t global = launch.global;
  if (local > 0) global = (global + local - 1) / local * local;
  const cl::NDRange local_range = local > 0 ? cl::NDRange(local) : cl::NullRange;
  NERFCL_CL_CHECK_CTX(queue_.enqueueNDRangeKernel(kernel, cl::NullRange, cl::NDRange(global), local_range),
                      "launching " + kernel_name(kernel) + " with global " + std::to_string(global) + ", local " +
                          std::to_string(local));
}

void Context::finish() { NERFCL_CL_CHECK(queue_.finish()); }

}  // namespace nerfcl
