// Registers the benchmarks whose code lives in bench/ (shared with their standalone executables)
// as `nerfcl bench step` and `nerfcl bench kernels`.
#include "../../bench/bench_kernels_main.h"
#include "../../bench/bench_step_main.h"
#include "bench_registry.h"

namespace {

const nerfcl::app::BenchRegistrar step_bench(
    "step", "one training step's time by phase (--compare-untuned: CLBlast defaults vs tuned)",
    nerfcl::bench::bench_step_main);
const nerfcl::app::BenchRegistrar kernels_bench("kernels", "rendering kernels' time, items/s and GB/s",
                                                nerfcl::bench::bench_kernels_main);

}  // namespace
