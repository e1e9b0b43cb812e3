# render/ empty-space skipping: scene box clipping, occupancy grid, ray marching into packed samples,
# visibility compaction (early termination) and the device prefix sum they use.
list(APPEND NERFCL_SOURCES src/render/aabb.cpp src/render/scan.cpp src/render/occupancy_grid.cpp
     src/render/ray_march.cpp src/render/grid_visibility.cpp)
list(APPEND NERFCL_KERNELS kernels/render/scan.cl kernels/render/occupancy.cl kernels/render/march.cl)
list(APPEND NERFCL_TESTS tests/render/test_scan.cpp tests/render/test_occupancy.cpp tests/render/test_ray_march.cpp
     tests/render/test_march_contraction.cpp)
list(APPEND NERFCL_TEST_AREAS occupancy)
list(APPEND NERFCL_BENCHES bench/bench_march.cpp)
