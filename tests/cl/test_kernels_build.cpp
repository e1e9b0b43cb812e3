// Every embedded kernel program builds on the test device with the default defines.
#include <catch2/catch.hpp>

#include "nerfcl/cl/kernel_registry.h"
#include "support/test_context.h"

using namespace nerfcl;

TEST_CASE("every embedded kernel builds on the test device", "[cl][build]") {
  Context& ctx = testing::test_context();
  const std::vector<std::string> names = kernel_program_names();
  REQUIRE(!names.empty());
  for (const std::string& name : names) {
    INFO("kernel file " << name);
    CHECK_NOTHROW(ctx.programs().program(name));
  }
}

TEST_CASE("a kernel with a syntax error throws with the build log", "[cl][build]") {
  Context& ctx = testing::test_context();
  // Defining a knob to garbage breaks the build of a valid file: the message must carry the log.
  try {
    ctx.programs().program("cl/random.cl", {{"nerfcl_u32x4", "}"}});
    FAIL("the build should have failed");
  } catch (const Error& error) {
    const std::string message = error.what();
    CHECK(message.find("cl/random.cl") != std::string::npos);
    CHECK(message.find("Build log") != std::string::npos);
    CHECK(message.find("-cl-std=CL1.2") != std::string::npos);
  }
}

TEST_CASE("unknown kernel files are reported with the registry", "[cl][build]") {
  CHECK_THROWS_WITH(kernel_source("render/does_not_exist.cl"), Catch::Contains("unknown kernel file"));
}
