// nerfcl devices: lists every OpenCL platform and device with the index --device accepts.
#include <cxxopts.hpp>
#include <iostream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/cl/device.h"
#include "nerfcl/util/error.h"

namespace {
int run_devices(int argc, char** argv) {
  cxxopts::Options options(argv[0], "List OpenCL platforms and devices");
  options.add_options()("h,help", "show this help");
  const auto parsed_or_help = nerfcl::app::parse_command_line(
      options, argc, argv,
      std::string("Select a device elsewhere with --device INDEX|NAME or $") + nerfcl::kDeviceEnvVar + ".\n");
  if (!parsed_or_help) return 0;
  const auto devices = nerfcl::list_devices();
  std::cout << nerfcl::format_device_table(devices);
  std::cout << "default: [" << nerfcl::select_device("").index << "]\n";
  return 0;
}
const nerfcl::app::CommandRegistrar registrar("devices", "list OpenCL platforms and devices", run_devices);
}  // namespace
