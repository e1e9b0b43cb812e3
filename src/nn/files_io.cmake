# nn_io/: the network's input and output ends: frequency encoding, pixel gathering, MSE loss.
list(APPEND NERFCL_SOURCES src/nn/encode_frequency.cpp src/nn/loss.cpp src/nn/pixels8.cpp)
list(APPEND NERFCL_KERNELS kernels/nn/encode_frequency.cl kernels/nn/loss.cl kernels/nn/pixels8.cl)
list(APPEND NERFCL_TESTS tests/nn/test_encode_frequency.cpp tests/nn/test_loss.cpp tests/nn/test_pixels8.cpp)
list(APPEND NERFCL_TEST_AREAS nn_io)
