// The collectives under a real mpirun (ctest `mpi_collectives`: 3 ranks on PoCL), and the data-parallel
// gradient sum of real fields: N ranks' share-gradients summed equal one device's full-batch gradient.
// Every rank runs every case in the same order; main() reduces the failure counts so all exit alike.
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>
#include <cmath>
#include <iostream>
#include <limits>
#include <random>

#include "nerfcl/distributed/data_parallel.h"
#include "nerfcl/distributed/mpi_communicator.h"
#include "nerfcl/nn/hash_field.h"
#include "nerfcl/nn/vanilla_field.h"
#include "nerfcl/render/occupancy_grid.h"
#include "nerfcl/train/pipeline.h"
#include "nerfcl/train/rank_sync.h"
#include "support/test_context.h"
#include "support/tiny_network.h"

using namespace nerfcl;
using nerfcl::testing::random_floats;
using nerfcl::testing::test_context;

namespace {
Communicator* g_comm = nullptr;
Communicator& comm() { return *g_comm; }

// Rank r's inputs, reproducible on every rank: values over many magnitudes, so addition order shows.
std::vector<float> rank_values(int rank, std::size_t n) {
  std::mt19937 rng(1000u + static_cast<unsigned>(rank));
  std::uniform_real_distribution<float> mantissa(-1.0f, 1.0f);
  std::uniform_int_distribution<int> exponent(-20, 20);
  std::vector<float> v(n);
  for (float& x : v) x = std::ldexp(mantissa(rng), exponent(rng));
  return v;
}
}  // namespace

TEST_CASE("sum_in_rank_order: the bits of (((x_0 + x_1) + x_2) ...) on every rank", "[mpi]") {
  REQUIRE(comm().size() >= 2);
  for (std::size_t n : {std::size_t(1), std::size_t(2), std::size_t(1000), std::size_t(100003)}) {
    std::vector<float> data = rank_values(comm().rank(), n);
    comm().sum_in_rank_order(data);
    std::vector<float> want = rank_values(0, n);
    for (int r = 1; r < comm().size(); ++r) {
      const std::vector<float> x = rank_values(r, n);
      for (std::size_t i = 0; i < n; ++i) want[i] = want[i] + x[i];
    }
    for (std::size_t i = 0; i < n; ++i) REQUIRE(data[i] == want[i]);  // bitwise: one order, fixed by rank
  }
  // The order is the ranks': 1e17 on rank 0, 1 on the middle ranks, -1e17 on the last. In rank order
  // every + 1 is lost against 1e17 (its ulp is 16) and the sum is exactly 0; an order that cancelled the
  // large values first would give the number of middle ranks.
  std::vector<double> d{comm().rank() == 0 ? 1e17 : (comm().rank() == comm().size() - 1 ? -1e17 : 1.0)};
  comm().sum_in_rank_order(d);
  CHECK(d[0] == 0.0);
}

TEST_CASE("sum_exact: exact int64 sums, overflow reported on every rank", "[mpi]") {
  std::vector<std::int64_t> v{std::int64_t(1) << 60, -(std::int64_t(comm().rank()) + 1), 0};
  REQUIRE(comm().sum_exact(v));
  const std::int64_t n = comm().size();
  CHECK(v[0] == n * (std::int64_t(1) << 60) / 1);  // n <= 7 keeps it in range
  CHECK(v[1] == -n * (n + 1) / 2);
  std::vector<std::int64_t> big{std::numeric_limits<std::int64_t>::max()};
  CHECK_FALSE(comm().sum_exact(big));
}

TEST_CASE("gather_all, broadcast, gather_to_root and max across ranks", "[mpi]") {
  const int rank = comm().rank(), size = comm().size();
  std::vector<float> mine(static_cast<std::size_t>(rank + 1), float(rank));  // rank r sends r + 1 copies of r
  const std::vector<float> all = comm().gather_all(mine);
  std::vector<float> want;
  for (int r = 0; r < size; ++r) want.insert(want.end(), static_cast<std::size_t>(r + 1), float(r));
  CHECK(all == want);
  std::vector<std::uint8_t> bytes = rank == 1 ? std::vector<std::uint8_t>{7, 8, 9} : std::vector<std::uint8_t>{};
  comm().broadcast(bytes, 1);
  CHECK(bytes == std::vector<std::uint8_t>{7, 8, 9});
  const auto parts = comm().gather_to_root(std::vector<std::uint8_t>(static_cast<std::size_t>(rank), 5), 0);
  if (rank == 0) {
    REQUIRE(parts.size() == static_cast<std::size_t>(size));
    for (int r = 0; r < size; ++r) CHECK(parts[static_cast<std::size_t>(r)].size() == static_cast<std::size_t>(r));
  } else {
    CHECK(parts.empty());
  }
  std::vector<double> m{double(rank), -double(rank)};
  comm().max(m);
  CHECK(m == std::vector<double>{double(size - 1), 0.0});
}

namespace {
// Shared samples of a gradient test: points in the box, unit directions, upstream gradients.
struct Samples {
  std::vector<float> points, dirs, grad_sigma, grad_rgb;
};
Samples make_samples(std::size_t n) {
  Samples s;
  s.points = random_floats(n * 3, -1.0f, 1.0f, 41);
  s.dirs = random_floats(n * 3, -1.0f, 1.0f, 42);
  for (std::size_t i = 0; i < n; ++i) {
    const double len = std::sqrt(double(s.dirs[3 * i]) * s.dirs[3 * i] + double(s.dirs[3 * i + 1]) * s.dirs[3 * i + 1] +
                                 double(s.dirs[3 * i + 2]) * s.dirs[3 * i + 2]) +
                       1e-3;
    for (int c = 0; c < 3; ++c) s.dirs[3 * i + c] = static_cast<float>(s.dirs[3 * i + c] / len);
  }
  s.grad_sigma = random_floats(n, -1e-2f, 1e-2f, 43);
  s.grad_rgb = random_floats(n * 3, -1e-2f, 1e-2f, 44);
  return s;
}

template <class T>
std::vector<T> slice(const std::vector<T>& v, Slice s, std::size_t width) {
  return std::vector<T>(v.begin() + static_cast<std::ptrdiff_t>(s.first * width),
                        v.begin() + static_cast<std::ptrdiff_t>((s.first + s.count) * width));
}

// Backward of field over samples [share) (the whole batch when share covers it); returns its gradient arena.
void backward_on(Context& ctx, RadianceField& field, const Samples& s, Slice share) {
  DeviceBuffer<float> p(ctx, slice(s.points, share, 3), "test.points"), d(ctx, slice(s.dirs, share, 3), "test.dirs");
  DeviceBuffer<float> raw(ctx, share.count, "test.raw"), rgb(ctx, share.count * 3, "test.rgb");
  DeviceBuffer<float> gs(ctx, slice(s.grad_sigma, share, 1), "test.gs"),
      gr(ctx, slice(s.grad_rgb, share, 3), "test.gr");
  field.forward(p, d, share.count, raw, rgb);
  field.backward(gs, gr, share.count);
}

// Relative L2 distance of two gradients, and NaN-safe: a NaN anywhere makes it NaN (which fails < bound).
double relative_l2(const std::vector<float>& a, const std::vector<float>& b) {
  double diff = 0, norm = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
    norm += double(b[i]) * b[i];
  }
  return std::sqrt(diff / norm);
}
}  // namespace

TEST_CASE("sum_gradients: the ranks' share-gradients add up to one device's full-batch gradient", "[mpi]") {
  Context& ctx = test_context();
  DataParallel parallel(comm());
  const std::size_t n = 3001;  // not a multiple of the rank count
  const Samples samples = make_samples(n);
  const Slice share = parallel.batch_share(n);
  const Slice whole{0, n};
  // Error bound: each gradient entry is a float sum over the samples (a GEMM's dot product, or the table's
  // exact fixed-point sum of float products); splitting it into N partial sums changes only the
  // association, so both results are within gamma_n ≈ n·2^-24 of the exact sum relative to the sum of
  // |terms|; for terms of random sign the difference behaves like sqrt(n)·2^-24 ≈ 3e-6 relative in L2.
  // 2e-5 leaves room for per-row GEMM differences between the full and the share sizes.
  SECTION("hash field: MLP floats and the table's fixed point") {
    HashFieldConfig config;
    config.grid.levels = 8;
    config.grid.log2_table_size = 14;
    config.grid.finest_resolution = 128;
    HashField field(ctx, config, {-1, -1, -1}, {1, 1, 1}, n, 5);
    backward_on(ctx, field, samples, whole);
    const std::vector<float> full = field.gradients().download();
    backward_on(ctx, field, samples, share);
    REQUIRE(parallel.sum_gradients(field, true));
    const std::vector<float> summed = field.gradients().download();
    const std::size_t table = field.table_parameter_count();
    const std::vector<float> full_table(full.begin(), full.begin() + table), full_mlp(full.begin() + table, full.end());
    const std::vector<float> sum_table(summed.begin(), summed.begin() + table),
        sum_mlp(summed.begin() + table, summed.end());
    CHECK(relative_l2(sum_table, full_table) < 2e-5);
    CHECK(relative_l2(sum_mlp, full_mlp) < 2e-5);
    CHECK(parallel.gradient_bytes_sent() > 0);
  }
  SECTION("vanilla field (the seed's MLP, small)") {
    VanillaFieldConfig config;
    config.mlp.depth = 4;
    config.mlp.width = 64;
    config.mlp.skips = {};
    VanillaField field(ctx, config, n, 9);
    backward_on(ctx, field, samples, whole);
    const std::vector<float> full = field.mlp().gradients().download();
    backward_on(ctx, field, samples, share);
    REQUIRE(parallel.sum_gradients(field, true));
    CHECK(relative_l2(field.mlp().gradients().download(), full) < 2e-5);
  }
  SECTION("a rank without samples adds zeros; no rank with samples: nobody steps") {
    HashFieldConfig config;
    config.grid.levels = 4;
    config.grid.log2_table_size = 12;
    HashField field(ctx, config, {-1, -1, -1}, {1, 1, 1}, n, 5);
    backward_on(ctx, field, samples, whole);
    const std::vector<float> full = field.gradients().download();
    const bool has = comm().rank() == 0;  // rank 0 alone had the batch
    if (has)
      backward_on(ctx, field, samples, whole);
    else
      field.gradients().fill(123.0f), field.grid().accumulator().fill(cl_long(77));  // stale values must not leak
    REQUIRE(parallel.sum_gradients(field, has));
    CHECK(field.gradients().download() == full);  // x + 0 + 0 = x exactly
    CHECK_FALSE(parallel.sum_gradients(field, false));
  }
}

TEST_CASE("the training pipeline on several ranks: the global batch's loss and gradients", "[mpi]") {
  // One process renders all B rays; each rank renders its share with the pipeline's data-parallel hooks
  // (loss scaled by share / B, gradients summed). The summed gradient must equal the full batch's, within
  // the float re-association bound of the gradient test above: were the scale missing, it would be N
  // times as large (relative error N - 1). Dense coarse + fine (two sums), and skipping (ray totals from
  // the march, the grid's probes split).
  Context& ctx = test_context();
  for (const bool skip : {false, true}) {
    INFO((skip ? "skipping" : "coarse + fine"));
    TrainConfig c = nerfcl::testing::tiny_network();
    c.coarse_samples = 16;
    c.fine_samples = 16;
    c.hierarchical = !skip;
    if (skip) {
      c.skip_empty = true;
      c.early_termination = 0;
      c.occupancy_resolution = 16;
      c.march_budget = 300;  // more than any ray marches: no ray dropped
      c.scene_box = {-1.5f, -1.5f, -1.5f, 1.5f, 1.5f, 1.5f};
    }
    const std::size_t batch = 301;
    // Rays from a ring of cameras at distance 4 towards points near the centre; keys are "pixel ids".
    std::vector<float> origins(batch * 3), directions(batch * 3);
    std::vector<cl_uint> keys(batch);
    const std::vector<float> jitter = random_floats(batch * 3, -0.4f, 0.4f, 5);
    for (std::size_t r = 0; r < batch; ++r) {
      const double angle = 0.1 * double(r);
      const double o[3] = {4 * std::cos(angle), 4 * std::sin(angle), 0.5};
      for (int a = 0; a < 3; ++a) {
        origins[3 * r + a] = float(o[a]);
        directions[3 * r + a] = float(jitter[3 * r + a] - o[a]) / 4.0f;
      }
      keys[r] = cl_uint(7 * r + 3);
    }
    const std::vector<float> target = random_floats(batch * 3, 0.0f, 1.0f, 6);
    DataParallel parallel(comm());
    const Slice share = parallel.batch_share(batch);
    const std::array<float, 3> background{1, 1, 1};
    NerfPipeline whole(ctx, c, batch, background), part(ctx, c, share.count, background);
    part.set_data_parallel(&parallel);
    whole.rays().origins.upload(origins);
    whole.rays().directions.upload(directions);
    whole.rays().keys.upload(keys);
    part.rays().origins.upload(origins.data() + 3 * share.first, 3 * share.count);
    part.rays().directions.upload(directions.data() + 3 * share.first, 3 * share.count);
    part.rays().keys.upload(keys.data() + share.first, share.count);
    DeviceBuffer<float> target_whole(ctx, target, "test.target"),
        target_part(
            ctx, std::vector<float>(target.begin() + 3 * share.first, target.begin() + 3 * (share.first + share.count)),
            "test.target_part");
    const RandomKey key{c.seed, 0};
    whole.update_occupancy(0);
    part.update_occupancy(0);
    REQUIRE(whole.forward(batch, true, key) == batch);
    REQUIRE(part.forward(share.count, true, key) == share.count);
    whole.loss(batch, target_whole);
    part.loss(share.count, target_part);
    whole.backward_and_step(batch, 0);
    part.backward_and_step(share.count, 0);
    // The loss: each rank's mean weighed by its rays (reduce_step) is the whole batch's mean.
    const auto [loss_whole, mse_whole] = whole.read_loss();
    const auto [loss_part, mse_part] = part.read_loss();
    const StepLocal total = reduce_step(comm(), {loss_part, mse_part, share.count, 0.0, false});
    CHECK(std::fabs(total.loss - loss_whole) <= 1e-5 * loss_whole);
    CHECK(total.rays == batch);
    std::vector<RadianceField*> fields_whole{&whole.coarse_field()}, fields_part{&part.coarse_field()};
    if (!skip) {
      fields_whole.push_back(whole.fine_field());
      fields_part.push_back(part.fine_field());
    }
    for (std::size_t f = 0; f < fields_whole.size(); ++f) {
      const GradientArrays::Floats a = fields_whole[f]->gradient_arrays().floats.front();
      const GradientArrays::Floats b = fields_part[f]->gradient_arrays().floats.front();
      std::vector<float> full(a.count), summed(b.count);
      a.buffer->download(full.data(), a.count, a.offset);
      b.buffer->download(summed.data(), b.count, b.offset);
      INFO("field " << f);
      CHECK(relative_l2(summed, full) < 2e-5);
    }
  }
}

TEST_CASE("occupancy updates with probes split over the ranks equal one process's, bit for bit", "[mpi]") {
  // The same field everywhere (same seed); one grid probes every cell itself, the other its rank's share
  // and the others' by probe_split. Through warm-up (every cell) and after it (occupied cells plus a random
  // quarter of the rest, from the cell list), with the mean-clamped threshold, as the trainer runs them.
  Context& ctx = test_context();
  DataParallel parallel(comm());
  HashFieldConfig field_config;
  field_config.grid.levels = 6;
  field_config.grid.log2_table_size = 12;
  HashField field(ctx, field_config, {-1, -1, -1}, {1, 1, 1}, 4096, 3);
  OccupancyConfig config;
  config.resolution = 32;
  config.update_interval = 1;
  config.warmup_steps = 2;
  config.chunk = 4096;  // several chunks per rank
  config.threshold_at_mean = true;
  config.occupied_during_warmup = false;
  config.activation = DensityActivation::Softplus;
  const Aabb box{{-1, -1, -1}, {1, 1, 1}};
  OccupancyGrid alone(ctx, box, config), shared(ctx, box, config), mixed(ctx, box, config);
  shared.set_probe_split(parallel.probe_split());
  DataParallel mixed_parallel(comm());  // as on ranks with different kinds of device: rank 0's grid wins
  mixed_parallel.set_mixed_devices(true);
  mixed.set_probe_split(mixed_parallel.probe_split());
  const DensityFn density = [&field](const DeviceBuffer<float>& p, std::size_t n, DeviceBuffer<float>& raw) {
    field.density(p, n, raw);
  };
  for (std::uint64_t step = 0; step < 5; ++step) {
    alone.update(step, density);
    shared.update(step, density);
    mixed.update(step, density);
    INFO("step " << step);
    REQUIRE(mixed.density().download() == alone.density().download());
    REQUIRE(mixed.occupancy().download() == alone.occupancy().download());
    REQUIRE(shared.density().download() == alone.density().download());
    REQUIRE(shared.occupancy().download() == alone.occupancy().download());
    REQUIRE(shared.coarse_occupancy().download() == alone.coarse_occupancy().download());
    // This rank probed its share only: about probed / N cells.
    CHECK(shared.last_probed() <= alone.last_probed() / comm().size() + 1);
  }
  const double occupied = alone.occupied_fraction();
  CHECK((occupied > 0.0 && occupied < 1.0));  // the threshold acted: neither empty nor full
}

int main(int argc, char* argv[]) {
  std::unique_ptr<Communicator> world = make_process_communicator(&argc, &argv);
  g_comm = world.get();
  if (!launched_by_mpi()) {
    std::cerr << "test_mpi_collectives must run under mpirun (ctest does so)\n";
    return 2;
  }
  int failures = 0;
  try {
    test_context();
    failures = Catch::Session().run(argc, argv);
  } catch (const std::exception& error) {
    std::cerr << "rank " << world->rank() << ": " << error.what() << "\n";
    failures = 1;
  }
  std::vector<double> worst{double(failures)};
  world->max(worst);  // every rank exits with the worst result
  nerfcl::testing::release_test_context();
  return worst[0] > 0 ? 1 : 0;
}
