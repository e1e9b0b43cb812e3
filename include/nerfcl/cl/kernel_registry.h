// Kernel sources embedded at build time (see cmake/nerfcl_kernels.cmake), looked up by relative name
// such as "render/composite.cl". $NERFCL_KERNEL_DIR, when set, overrides them from a folder.
#pragma once

#include <map>
#include <string>
#include <vector>

namespace nerfcl {

// name -> source text of every embedded kernel and shared header (generated).
const std::map<std::string, std::string>& embedded_kernels();

// Environment variable naming a folder laid out like kernels/ whose files replace the embedded ones.
constexpr const char* kKernelDirEnvVar = "NERFCL_KERNEL_DIR";

// Source of one kernel file: from $NERFCL_KERNEL_DIR/<name> when that file exists, else embedded.
// Throws Error naming the known kernels when name is unknown.
std::string kernel_source(const std::string& name);

// Names of the embedded kernel programs (the .cl files, not shared headers or the prelude).
std::vector<std::string> kernel_program_names();

}  // namespace nerfcl
