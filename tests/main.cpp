// Catch2 entry point of the test suite; prints the device under test once.
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>
#include <iostream>

#include "support/test_context.h"

int main(int argc, char* argv[]) {
  try {
    const nerfcl::DeviceInfo& info = nerfcl::testing::test_context().info();
    std::cerr << "nerfcl tests on [" << info.index << "] " << info.device_name << " (" << info.platform_name << ", "
              << info.driver_version << ")\n";
  } catch (const std::exception& error) {
    std::cerr << "cannot open an OpenCL device for the tests: " << error.what() << "\n";
    return 2;
  }
  const int failures = Catch::Session().run(argc, argv);
  nerfcl::testing::release_test_context();
  return failures;
}
