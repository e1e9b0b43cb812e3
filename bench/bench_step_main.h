// The step benchmark shared by the standalone `bench_step` and `nerfcl bench step`: time of one
// training step split by phase, optionally with CLBlast's defaults against the saved GEMM tuning.
#pragma once

namespace nerfcl::bench {

// Parses argv (argv[0] names the program in messages), runs, prints, writes --json; returns the exit
// code and never throws.
int bench_step_main(int argc, char** argv);

}  // namespace nerfcl::bench
