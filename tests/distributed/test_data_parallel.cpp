// Data-parallel training on one process's side: the rank split of batches and probes. The collectives
// themselves run under mpirun in tests/distributed/test_mpi_collectives.cpp and the end-to-end
// two-rank runs in tests/distributed/test_mpi_training.cpp.
#include <catch2/catch.hpp>

#include "nerfcl/distributed/communicator.h"
#include "nerfcl/distributed/data_parallel.h"

using namespace nerfcl;

TEST_CASE("split_by_rank: contiguous slices in rank order that cover the batch", "[distributed]") {
  for (std::size_t total : {0u, 1u, 7u, 2048u, 2049u})
    for (int size : {1, 2, 3, 5}) {
      std::size_t next = 0;
      for (int rank = 0; rank < size; ++rank) {
        const Slice slice = split_by_rank(total, rank, size);
        REQUIRE(slice.first == next);
        // Equal split: sizes differ by at most one, the larger ones first.
        REQUIRE((slice.count == total / size || slice.count == total / size + 1));
        next += slice.count;
      }
      REQUIRE(next == total);
    }
  // Weighted: boundaries at floor(total · cumulative weight / sum).
  const std::vector<double> weights{3.0, 1.0};
  CHECK(split_by_rank(2048, 0, 2, weights).count == 1536);
  CHECK(split_by_rank(2048, 1, 2, weights).first == 1536);
  CHECK(split_by_rank(2048, 1, 2, weights).count == 512);
  CHECK(split_by_rank(10, 1, 3, {1.0, 1.0, 1.0}).first == 3);  // floor(10/3)
  CHECK(split_by_rank(10, 2, 3, {1.0, 1.0, 1.0}).count == 4);
  CHECK_THROWS_WITH(split_by_rank(10, 0, 2, {1.0, -1.0}), Catch::Contains("positive"));
  CHECK_THROWS_WITH(split_by_rank(10, 2, 2), Catch::Contains("rank 2 of 2"));
}

TEST_CASE("one process: the data-parallel step changes nothing", "[distributed]") {
  const auto alone = make_single_process();
  DataParallel parallel(*alone);
  CHECK(parallel.alone());
  CHECK(parallel.total_rays(1234) == 1234);
  CHECK(parallel.batch_share(2048).first == 0);
  CHECK(parallel.batch_share(2048).count == 2048);
  CHECK(!parallel.probe_split().range);  // no split: the grid probes every cell itself
  std::vector<float> values{1.5f, -2.0f};
  alone->sum_in_rank_order(values);
  CHECK(values == std::vector<float>{1.5f, -2.0f});
  CHECK(parallel.sync_seconds() == 0.0);
}
