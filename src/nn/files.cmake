# nn/: the GEMM entry point (CLBlast, nerfcl's CPU kernel), activations, linear layers, the NeRF MLP and Adam. (Encodings and
# the loss are listed by src/nn/files_io.cmake.)
list(APPEND NERFCL_SOURCES src/cl/gemm.cpp src/cl/gemm_cpu.cpp src/nn/activation.cpp src/nn/linear.cpp src/nn/mlp.cpp src/nn/adam.cpp)
list(APPEND NERFCL_KERNELS kernels/cl/gemm_cpu.cl kernels/nn/activation.cl kernels/nn/adam.cl)
list(APPEND NERFCL_TESTS tests/nn/test_gemm.cpp tests/cl/test_gemm_cpu.cpp tests/nn/test_activation.cpp tests/nn/test_linear.cpp
     tests/nn/test_mlp.cpp tests/nn/test_mlp_gradcheck.cpp tests/nn/test_adam.cpp tests/nn/test_mlp_train.cpp)
list(APPEND NERFCL_TEST_AREAS nn)
list(APPEND NERFCL_BENCHES bench/bench_mlp.cpp)
