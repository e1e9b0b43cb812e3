// OpenCL device discovery and selection.
#include "nerfcl/cl/device.h"

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <sstream>

#include "nerfcl/cl/check.h"

namespace nerfcl {
namespace {

std::string platform_string(cl_platform_id platform, cl_platform_info what) {
  size_t size = 0;
  NERFCL_CL_CHECK(clGetPlatformInfo(platform, what, 0, nullptr, &size));
  std::string value(size, '\0');
  NERFCL_CL_CHECK(clGetPlatformInfo(platform, what, size, value.data(), nullptr));
  while (!value.empty() && (value.back() == '\0' || value.back() == ' ')) value.pop_back();
  return value;
}

std::string device_string(cl_device_id device, cl_device_info what) {
  size_t size = 0;
  NERFCL_CL_CHECK(clGetDeviceInfo(device, what, 0, nullptr, &size));
  std::string value(size, '\0');
  NERFCL_CL_CHECK(clGetDeviceInfo(device, what, size, value.data(), nullptr));
  while (!value.empty() && (value.back() == '\0' || value.back() == ' ')) value.pop_back();
  return value;
}

template <typename T>
T device_value(cl_device_id device, cl_device_info what) {
  T value{};
  NERFCL_CL_CHECK(clGetDeviceInfo(device, what, sizeof(T), &value, nullptr));
  return value;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

const char* kNoPlatformHint =
    "no OpenCL platform found. Install an OpenCL driver: on Debian/Ubuntu, for any CPU, "
    "`apt-get install pocl-opencl-icd ocl-icd-libopencl1` (PoCL); for GPUs, your vendor's ICD "
    "(e.g. nvidia-opencl-icd, mesa-opencl-icd, intel-opencl-icd). Check with `clinfo -l`.";

}  // namespace

std::string DeviceInfo::type_name() const {
  if (type & CL_DEVICE_TYPE_GPU) return "GPU";
  if (type & CL_DEVICE_TYPE_CPU) return "CPU";
  if (type & CL_DEVICE_TYPE_ACCELERATOR) return "accelerator";
  return "other";
}

std::string DeviceInfo::cache_key() const { return platform_name + " | " + device_name + " | " + driver_version; }

namespace {
// A byte count or size from the environment ("134217728", "128M", "1G"; K/M/G are powers of 1024), or 0
// when unset; a malformed value is an error naming the variable.
std::uint64_t limit_from_environment(const char* variable) {
  const char* text = std::getenv(variable);
  if (!text || !*text) return 0;
  char* end = nullptr;
  const unsigned long long value = std::strtoull(text, &end, 10);
  std::uint64_t scale = 1;
  if (*end == 'K' || *end == 'k') scale = 1ull << 10;
  if (*end == 'M' || *end == 'm') scale = 1ull << 20;
  if (*end == 'G' || *end == 'g') scale = 1ull << 30;
  if (scale > 1) ++end;
  if (end == text || *end != '\0' || value == 0)
    throw Error(std::string(variable) + "='" + text + "': expected a positive number, optionally with K, M or G");
  return value * scale;
}
}  // namespace

void apply_limit_overrides(DeviceInfo& info) {
  if (const std::uint64_t v = limit_from_environment(kMaxAllocationEnvVar))
    info.max_allocation = std::min(info.max_allocation, v);
  if (const std::uint64_t v = limit_from_environment(kGlobalMemoryEnvVar))
    info.global_memory = std::min(info.global_memory, v);
  if (const std::uint64_t v = limit_from_environment(kMaxWorkGroupEnvVar))
    info.max_work_group = std::min<std::size_t>(info.max_work_group, static_cast<std::size_t>(v));
  info.max_allocation = std::min(info.max_allocation, info.global_memory);
}

std::vector<DeviceInfo> list_devices() {
  cl_uint platform_count = 0;
  const cl_int status = clGetPlatformIDs(0, nullptr, &platform_count);
  if (status == -1001 /* CL_PLATFORM_NOT_FOUND_KHR */ || platform_count == 0) throw Error(kNoPlatformHint);
  NERFCL_CL_CHECK(status);
  std::vector<cl_platform_id> platforms(platform_count);
  NERFCL_CL_CHECK(clGetPlatformIDs(platform_count, platforms.data(), nullptr));

  std::vector<DeviceInfo> devices;
  for (cl_platform_id platform : platforms) {
    cl_uint device_count = 0;
    const cl_int dstatus = clGetDeviceIDs(platform, CL_DEVICE_TYPE_ALL, 0, nullptr, &device_count);
    if (dstatus == CL_DEVICE_NOT_FOUND || device_count == 0) continue;
    NERFCL_CL_CHECK(dstatus);
    std::vector<cl_device_id> ids(device_count);
    NERFCL_CL_CHECK(clGetDeviceIDs(platform, CL_DEVICE_TYPE_ALL, device_count, ids.data(), nullptr));
    for (cl_device_id id : ids) {
      DeviceInfo info;
      info.index = static_cast<int>(devices.size());
      info.platform = platform;
      info.device = id;
      info.platform_name = platform_string(platform, CL_PLATFORM_NAME);
      info.platform_version = platform_string(platform, CL_PLATFORM_VERSION);
      info.device_name = device_string(id, CL_DEVICE_NAME);
      info.vendor = device_string(id, CL_DEVICE_VENDOR);
      info.driver_version = device_string(id, CL_DRIVER_VERSION);
      info.device_version = device_string(id, CL_DEVICE_VERSION);
      info.opencl_c_version = device_string(id, CL_DEVICE_OPENCL_C_VERSION);
      info.type = device_value<cl_device_type>(id, CL_DEVICE_TYPE);
      info.compute_units = device_value<cl_uint>(id, CL_DEVICE_MAX_COMPUTE_UNITS);
      info.global_memory = device_value<cl_ulong>(id, CL_DEVICE_GLOBAL_MEM_SIZE);
      info.local_memory = device_value<cl_ulong>(id, CL_DEVICE_LOCAL_MEM_SIZE);
      info.max_allocation = device_value<cl_ulong>(id, CL_DEVICE_MAX_MEM_ALLOC_SIZE);
      info.max_work_group = device_value<size_t>(id, CL_DEVICE_MAX_WORK_GROUP_SIZE);
      apply_limit_overrides(info);
      devices.push_back(info);
    }
  }
  if (devices.empty()) throw Error(kNoPlatformHint);
  return devices;
}

DeviceInfo select_device(const std::string& selector_in) {
  std::string selector = selector_in;
  if (selector.empty()) {
    if (const char* env = std::getenv(kDeviceEnvVar)) selector = env;
  }
  const std::vector<DeviceInfo> devices = list_devices();
  if (selector.empty()) {
    for (const DeviceInfo& d : devices)
      if (d.is_gpu()) return d;
    for (const DeviceInfo& d : devices)
      if (d.is_cpu()) return d;
    return devices.front();
  }
  const bool numeric = std::all_of(selector.begin(), selector.end(), [](unsigned char c) { return std::isdigit(c); });
  if (numeric) {
    const long index = std::strtol(selector.c_str(), nullptr, 10);
    if (index >= 0 && index < static_cast<long>(devices.size())) return devices[static_cast<size_t>(index)];
  } else {
    const std::string needle = lower(selector);
    for (const DeviceInfo& d : devices)
      if (lower(d.platform_name + " " + d.device_name).find(needle) != std::string::npos) return d;
  }
  throw Error("no OpenCL device matches '" + selector + "'; available devices:\n" + format_device_table(devices));
}

std::string format_device_table(const std::vector<DeviceInfo>& devices) {
  std::ostringstream out;
  for (const DeviceInfo& d : devices) {
    out << "[" << d.index << "] " << d.type_name() << "  " << d.device_name << "\n"
        << "    platform: " << d.platform_name << " (" << d.platform_version << ")\n"
        << "    vendor: " << d.vendor << ", driver " << d.driver_version << "\n"
        << "    compute units: " << d.compute_units << ", global memory: " << (d.global_memory >> 20)
        << " MiB, max allocation: " << (d.max_allocation >> 20) << " MiB, local memory: " << (d.local_memory >> 10)
        << " KiB, max work-group: " << d.max_work_group << "\n"
        << "    " << d.device_version << "; " << d.opencl_c_version << "\n";
  }
  return out.str();
}

}  // namespace nerfcl
