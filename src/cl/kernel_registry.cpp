// Lookup of embedded kernel sources, with the development override folder.
#include "nerfcl/cl/kernel_registry.h"

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "nerfcl/util/error.h"

namespace nerfcl {

std::string kernel_source(const std::string& name) {
  if (const char* dir = std::getenv(kKernelDirEnvVar)) {
    std::ifstream file(std::string(dir) + "/" + name, std::ios::binary);
    if (file) {
      std::ostringstream text;
      text << file.rdbuf();
      return text.str();
    }
  }
  const auto& registry = embedded_kernels();
  const auto it = registry.find(name);
  if (it == registry.end()) {
    std::string known;
    for (const auto& entry : registry) known += " " + entry.first;
    throw Error("unknown kernel file '" + name + "'; embedded:" + known);
  }
  return it->second;
}

std::vector<std::string> kernel_program_names() {
  std::vector<std::string> names;
  for (const auto& entry : embedded_kernels()) {
    const std::string& name = entry.first;
    const bool is_cl = name.size() > 3 && name.compare(name.size() - 3, 3, ".cl") == 0;
    if (is_cl && name.rfind("common/", 0) != 0) names.push_back(name);
  }
  return names;
}

}  // namespace nerfcl
