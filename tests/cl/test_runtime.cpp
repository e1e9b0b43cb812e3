// Device selection, named buffers and CL error reporting.
#include <catch2/catch.hpp>

#include "nerfcl/cl/context.h"
#include "support/test_context.h"

using namespace nerfcl;

TEST_CASE("devices are listed and selectable by index and by name", "[cl]") {
  const std::vector<DeviceInfo> devices = list_devices();
  REQUIRE(!devices.empty());
  for (std::size_t i = 0; i < devices.size(); ++i) CHECK(devices[i].index == static_cast<int>(i));
  const DeviceInfo& first = devices.front();
  CHECK(select_device("0").device == first.device);
  // Case-insensitive substring of the device name.
  std::string upper = first.device_name.substr(0, 6);
  for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  CHECK(select_device(upper).device == devices[static_cast<size_t>(select_device(upper).index)].device);
  CHECK_THROWS_WITH(select_device("no-such-device-xyz"), Catch::Contains("no OpenCL device matches"));
  CHECK_THROWS_WITH(select_device("999"), Catch::Contains("available devices"));
  const std::string table = format_device_table(devices);
  CHECK(table.find(first.device_name) != std::string::npos);
  CHECK(table.find("OpenCL C") != std::string::npos);
}

TEST_CASE("device buffers round-trip and name themselves in errors", "[cl]") {
  Context& ctx = testing::test_context();
  DeviceBuffer<float> buffer(ctx, 10, "test.values");
  std::vector<float> host(10);
  for (int i = 0; i < 10; ++i) host[i] = 0.5f * i;
  buffer.upload(host);
  // Every float comparison here is exact on any device: upload, fill, copy and download only move bits.
  CHECK(buffer.download() == host);
  buffer.fill(3.0f, 2, 3);
  const std::vector<float> filled = buffer.download();
  CHECK(filled[1] == 0.5f);
  CHECK(filled[2] == 3.0f);
  CHECK(filled[4] == 3.0f);
  CHECK(filled[5] == 2.5f);
  CHECK_THROWS_WITH(buffer.upload(std::vector<float>(11)), Catch::Contains("test.values"));
  CHECK_THROWS_WITH(buffer.upload(std::vector<float>(2), 9), Catch::Contains("exceeds buffer 'test.values'"));
  DeviceBuffer<float> copy(ctx, 10, "test.copy");
  copy.copy_from(buffer, 10);
  CHECK(copy.download() == filled);
  DeviceBuffer<float> empty(ctx, 0, "test.empty");
  CHECK(empty.size() == 0);
  CHECK(empty.download().empty());
}

TEST_CASE("CL errors name the call, the code and the place", "[cl]") {
  try {
    NERFCL_CL_CHECK(CL_INVALID_WORK_GROUP_SIZE);
    FAIL("must throw");
  } catch (const Error& error) {
    const std::string message = error.what();
    CHECK(message.find("CL_INVALID_WORK_GROUP_SIZE") != std::string::npos);
    CHECK(message.find("test_runtime.cpp") != std::string::npos);
  }
  CHECK(cl_status_name(-9999) == "CL_UNKNOWN(-9999)");
}

TEST_CASE("work-group sizes and buffer sizes are checked against the device's own limits", "[cl][limits]") {
  Context& ctx = testing::test_context();
  const std::size_t device_max = ctx.info().max_work_group;
  // Fixed-group kernels get the largest power of two <= the preferred size the device allows (integers: exact).
  for (std::size_t preferred : {std::size_t(1), std::size_t(64), std::size_t(100), std::size_t(256)}) {
    const std::size_t g = ctx.group_size_for(preferred);
    INFO("preferred " << preferred << " -> " << g);
    CHECK((g & (g - 1)) == 0);
    CHECK(g <= std::min(preferred, device_max));
    CHECK(2 * g > std::min(preferred, device_max));
  }
  // A kernel compiled for groups of 64 (reqd_work_group_size) launched with 32 is a named error, not a
  // driver's CL_INVALID_WORK_GROUP_SIZE.
  if (device_max >= 64) {
    cl::Kernel& kernel = ctx.kernel("nn/loss.cl", "mse_partial", {{"NERFCL_LOSS_GROUP", "64"}});
    DeviceBuffer<float> pred(ctx, 64, "wg.pred"), target(ctx, 64, "wg.target"), grad(ctx, 64, "wg.grad"),
        partials(ctx, 64, "wg.partials");
    CHECK_THROWS_WITH(ctx.run(kernel, {64, 32}, pred, target, cl_uint(64), 1.0f, grad, partials),
                      Catch::Contains("mse_partial is compiled for work-groups of 64 items"));
    ctx.run(kernel, {64, 64}, pred, target, cl_uint(64), 1.0f, grad, partials);  // the right size runs
    ctx.finish();
  }
  // A buffer past the largest allocation is refused before OpenCL sees it, naming it and the limit, and
  // the tally of held memory is unchanged by the refusal and returns to its start when buffers go.
  const std::size_t held = ctx.allocated_device_memory();
  const std::size_t too_many = static_cast<std::size_t>(ctx.info().max_allocation / sizeof(float)) + 1;
  CHECK_THROWS_AS(DeviceBuffer<float>(ctx, too_many, "wg.huge"), DeviceMemoryError);
  CHECK_THROWS_WITH(DeviceBuffer<float>(ctx, too_many, "wg.huge"),
                    Catch::Contains("buffer 'wg.huge'") && Catch::Contains("CL_DEVICE_MAX_MEM_ALLOC_SIZE"));
  CHECK(ctx.allocated_device_memory() == held);
  {
    DeviceBuffer<float> a(ctx, 1000, "wg.a");
    DeviceBuffer<float> b = std::move(a);
    CHECK(ctx.allocated_device_memory() == held + 4000);
  }
  CHECK(ctx.allocated_device_memory() == held);
}
