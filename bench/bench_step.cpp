// bench_step: time of one training step split by phase (bench_step_main.h; also `nerfcl bench step`).
#include "bench_step_main.h"

int main(int argc, char** argv) { return nerfcl::bench::bench_step_main(argc, argv); }
