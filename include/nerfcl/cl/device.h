// OpenCL platform/device discovery and selection (by index, by name substring, or the default).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "nerfcl/cl/opencl.h"

namespace nerfcl {

// Everything `nerfcl devices` prints about one device, plus the handles to open it.
struct DeviceInfo {
  int index = -1;  // position in the flattened (platform, device) list
  cl_platform_id platform = nullptr;
  cl_device_id device = nullptr;
  std::string platform_name;
  std::string platform_version;
  std::string device_name;
  std::string vendor;
  std::string driver_version;
  std::string device_version;    // "OpenCL 3.0 ..."
  std::string opencl_c_version;  // "OpenCL C 1.2 ..."
  cl_device_type type = 0;
  unsigned compute_units = 0;
  std::uint64_t global_memory = 0;
  std::uint64_t local_memory = 0;
  std::uint64_t max_allocation = 0;
  std::size_t max_work_group = 0;

  bool is_gpu() const { return (type & CL_DEVICE_TYPE_GPU) != 0; }
  bool is_cpu() const { return (type & CL_DEVICE_TYPE_CPU) != 0; }
  std::string type_name() const;  // "GPU", "CPU", "accelerator", ...
  // Stable key for per-device caches: platform, device name and driver version.
  std::string cache_key() const;
};

// Every device of every platform, in platform order. Throws Error (with how to install PoCL) when
// the machine has no OpenCL platform at all.
std::vector<DeviceInfo> list_devices();

// Environment variables that lower a device's limits as nerfcl sees them (never raise them), to test
// on a big device what a small one does: the largest single allocation, the global memory, and the
// work-group size. Values are bytes (or items), with an optional K, M or G suffix.
constexpr const char* kMaxAllocationEnvVar = "NERFCL_MAX_ALLOC_BYTES";
constexpr const char* kGlobalMemoryEnvVar = "NERFCL_GLOBAL_MEM_BYTES";
constexpr const char* kMaxWorkGroupEnvVar = "NERFCL_MAX_WORK_GROUP";
// Applies those variables to info (list_devices does it for every device).
void apply_limit_overrides(DeviceInfo& info);

// Environment variable consulted when no --device is given.
constexpr const char* kDeviceEnvVar = "NERFCL_DEVICE";

// Picks a device: selector "" means $NERFCL_DEVICE, and if that is unset the first GPU, else the
// first CPU, else the first device. A selector of digits is an index into list_devices(); anything
// else is a case-insensitive substring of "platform name + device name". Throws Error listing the
// devices when nothing matches.
DeviceInfo select_device(const std::string& selector);

// Human-readable table of devices, one per line, with index, type, vendor, driver, CUs, memory, OpenCL C.
std::string format_device_table(const std::vector<DeviceInfo>& devices);

}  // namespace nerfcl
