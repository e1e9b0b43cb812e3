// The rendering-kernel benchmark shared by the standalone `bench_kernels` and `nerfcl bench kernels`:
// each render / loss kernel's time, items/s and GB/s at the seed's sizes.
#pragma once

namespace nerfcl::bench {

// Parses argv (argv[0] names the program in messages), runs, prints, writes --json; returns the exit
// code and never throws.
int bench_kernels_main(int argc, char** argv);

}  // namespace nerfcl::bench
