# nn_hash/: the hash-grid model (Instant-NGP): multiresolution hash encoding, spherical-harmonics
# direction encoding, and the HashField radiance field built on them.
list(APPEND NERFCL_SOURCES src/nn/hash_grid.cpp src/nn/hash_adam.cpp src/nn/encode_sh.cpp src/nn/hash_field.cpp)
list(APPEND NERFCL_KERNELS kernels/nn/hash_grid.cl kernels/nn/hash_adam.cl kernels/nn/encode_sh.cl kernels/nn/hash_field.cl)
list(APPEND NERFCL_TESTS tests/nn/test_hash_grid.cpp tests/nn/test_encode_sh.cpp tests/nn/test_hash_field.cpp
     tests/nn/test_hash_adam.cpp)
list(APPEND NERFCL_TEST_AREAS hash)
list(APPEND NERFCL_BENCHES bench/bench_hash.cpp)
