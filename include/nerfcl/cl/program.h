// The one program builder: defines + shared prelude + kernel file, built with -cl-std=CL1.2 and
// cached per (device, options, source hash). Build failures throw with the full log.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "nerfcl/cl/opencl.h"

namespace nerfcl {

// Compile-time knobs passed as -D options; ordered so equal sets give equal cache keys.
using Defines = std::map<std::string, std::string>;

// Files prepended, in order, to every program (shared host/device headers, then helpers).
const std::vector<std::string>& prelude_files();

class ProgramCache {
 public:
  ProgramCache(cl::Context context, cl::Device device);

  // Builds (or returns the cached) program for one kernel file with the given defines.
  const cl::Program& program(const std::string& file, const Defines& defines = {});

  // A kernel object of that program; cached, so repeated calls are cheap. The same cl::Kernel is
  // returned each time: set all its arguments before every launch.
  cl::Kernel& kernel(const std::string& file, const std::string& entry, const Defines& defines = {});

  // Build options string (as passed to clBuildProgram) for a set of defines.
  static std::string build_options(const Defines& defines);

  std::size_t programs_built() const { return programs_.size(); }

 private:
  cl::Context context_;
  cl::Device device_;
  std::map<std::string, cl::Program> programs_;  // key: options + '\n' + source hash
  std::map<std::string, cl::Kernel> kernels_;    // key: program key + '\n' + entry
  std::string program_key(const std::string& file, const Defines& defines, std::string* source_out);
};

}  // namespace nerfcl
