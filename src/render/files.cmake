# render/: camera rays, NDC rays of forward-facing scenes, depth samplers, importance sampling, differentiable compositing,
# the distortion loss on ray weights.
list(APPEND NERFCL_SOURCES src/render/rays.cpp src/render/samplers.cpp src/render/importance.cpp
     src/render/composite.cpp src/render/distortion.cpp src/render/supersample.cpp
     src/render/ndc.cpp src/render/contraction.cpp)
list(APPEND NERFCL_KERNELS kernels/render/rays.cl kernels/render/samplers.cl kernels/render/importance.cl
     kernels/render/composite.cl kernels/render/distortion.cl kernels/render/ndc.cl kernels/render/supersample.cl)
list(APPEND NERFCL_TESTS tests/render/reference.cpp tests/render/test_rays.cpp tests/render/test_samplers.cpp
     tests/render/test_importance.cpp tests/render/test_composite.cpp tests/render/test_composite_grad.cpp tests/render/test_distortion.cpp
     tests/render/test_stress.cpp tests/render/test_batching.cpp tests/render/test_ndc.cpp tests/render/test_supersample.cpp)
list(APPEND NERFCL_TEST_AREAS render)
list(APPEND NERFCL_BENCHES bench/bench_kernels.cpp)
