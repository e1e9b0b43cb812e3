// Program building and caching.
#include "nerfcl/cl/program.h"

#include <functional>

#include "nerfcl/cl/check.h"
#include "nerfcl/cl/kernel_registry.h"

namespace nerfcl {

const std::vector<std::string>& prelude_files() {
  static const std::vector<std::string> files = {"shared/philox.h", "shared/layout.h", "common/prelude.cl",
                                                 "common/density.cl", "common/contraction.cl"};
  return files;
}

ProgramCache::ProgramCache(cl::Context context, cl::Device device)
    : context_(std::move(context)), device_(std::move(device)) {}

std::string ProgramCache::build_options(const Defines& defines) {
  // No fast-math flags: the trainer must see NaN and inf when they happen.
  std::string options = "-cl-std=CL1.2";
  for (const auto& [name, value] : defines) options += " -D" + name + "=" + value;
  return options;
}

std::string ProgramCache::program_key(const std::string& file, const Defines& defines, std::string* source_out) {
  std::string source;
  for (const std::string& part : prelude_files()) source += kernel_source(part) + "\n";
  source += "#line 1\n" + kernel_source(file);
  const std::string key = build_options(defines) + "\n" + file + "\n" +
                          std::to_string(std::hash<std::string>{}(source)) + ":" + std::to_string(source.size());
  if (source_out) *source_out = std::move(source);
  return key;
}

const cl::Program& ProgramCache::program(const std::string& file, const Defines& defines) {
  std::string source;
  const std::string key = program_key(file, defines, &source);
  auto it = programs_.find(key);
  if (it != programs_.end()) return it->second;

  cl_int status = CL_SUCCESS;
  cl::Program program(context_, source, false, &status);
  NERFCL_CL_CHECK_CTX(status, "creating program " + file);
  const std::string options = build_options(defines);
  status = program.build(std::vector<cl::Device>{device_}, options.c_str());
  if (status != CL_SUCCESS) {
    std::string log;
    program.getBuildInfo(device_, CL_PROGRAM_BUILD_LOG, &log);
    throw Error("building kernel file '" + file + "' with options '" + options + "' failed (" + cl_status_name(status) +
                "). Build log:\n" + log);
  }
  return programs_.emplace(key, std::move(program)).first->second;
}

cl::Kernel& ProgramCache::kernel(const std::string& file, const std::string& entry, const Defines& defines) {
  // Fast path for the hot loop: the source of a file does not change within a process, so the
  // kernel key needs no source hash (the program key, computed on a miss, has one).
  const std::string key = file + "\n" + build_options(defines) + "\n" + entry;
  auto it = kernels_.find(key);
  if (it != kernels_.end()) return it->second;
  const cl::Program& built = program(file, defines);
  cl_int status = CL_SUCCESS;
  cl::Kernel kernel(built, entry.c_str(), &status);
  NERFCL_CL_CHECK_CTX(status, "creating kernel " + entry + " from " + file);
  return kernels_.emplace(key, std::move(kernel)).first->second;
}

}  // namespace nerfcl
