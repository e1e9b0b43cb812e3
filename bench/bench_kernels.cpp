// bench_kernels: rendering kernels' throughput (bench_kernels_main.h; also `nerfcl bench kernels`).
#include "bench_kernels_main.h"

int main(int argc, char** argv) { return nerfcl::bench::bench_kernels_main(argc, argv); }
