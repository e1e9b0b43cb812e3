// nerfcl devices: lists every OpenCL platform and device with the index --device accepts.
#include <cxxopts.hpp>

#include <iostream>

#include "command.h"
#include "nerfcl/cl/device.h"
#include "nerfcl/util/error.h"

namespace {
int run_devices(int argc, char** argv) {
  cxxopts::Options options(argv[0], "List OpenCL platforms and devices");
  options.add_options()("h,help", "show this help");
  const auto parsed = options.parse(argc, argv);
  if (parsed.count("help")) {
    std::cout << options.help() << "\nSelect a device elsewhere with --device INDEX|NAME or $" << nerfcl::kDeviceEnvVar
              << ".\n";
    return 0;
  }
  if (!parsed.unmatched().empty()) throw nerfcl::Error("unexpected argument '" + parsed.unmatched().front() + "'");
  const auto devices = nerfcl::list_devices();
  std::cout << nerfcl::format_device_table(devices);
  std::cout << "default: [" << nerfcl::select_device("").index << "]\n";
  return 0;
}
const nerfcl::app::CommandRegistrar registrar("devices", "list OpenCL platforms and devices", run_devices);
}  // namespace
