# cl/: device discovery, context, buffers, program builder, kernel registry.
list(APPEND NERFCL_SOURCES src/cl/check.cpp src/cl/device.cpp src/cl/context.cpp src/cl/program.cpp
     src/cl/kernel_registry.cpp)
list(APPEND NERFCL_KERNELS include/nerfcl/shared/philox.h include/nerfcl/shared/layout.h kernels/common/prelude.cl
     kernels/common/density.cl kernels/common/contraction.cl
     kernels/cl/random.cl)
list(APPEND NERFCL_TESTS tests/cl/test_runtime.cpp tests/cl/test_kernels_build.cpp tests/cl/test_philox.cpp)
list(APPEND NERFCL_TEST_AREAS cl)
list(APPEND NERFCL_APP_SOURCES src/app/cmd_devices.cpp)
