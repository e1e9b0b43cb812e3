// nerfcl_blas_timer: times OpenBLAS on the given shapes in a process of its own, so `nerfcl bench gemm`
// can start it without the environment variables that hold OpenBLAS to older kernels (tune_measure.cpp).
#include "nerfcl/cl/gemm_tuning.h"

int main(int argc, char** argv) { return nerfcl::blas_timer_main(argc, argv); }
