# nerfcl: a NeRF trainer and renderer whose heavy steps are OpenCL kernels and CLBlast GEMMs.
cmake_minimum_required(VERSION 3.25)
project(nerfcl VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(NERFCL_BUILD_TESTS "Build the Catch2 test suite" ON)
option(NERFCL_BUILD_BENCH "Build the benchmarks" ON)
option(NERFCL_BUILD_FUZZ "Build libFuzzer targets (needs clang)" OFF)
# The lean build (the portable benchmark bundle, docs/bundle.md): no OpenImageIO, OpenVDB, MPI or web viewer;
# images through stb, CLBlast and libstdc++ linked statically (cmake/lean.cmake).
option(NERFCL_LEAN "Lean, portable build: needs only an OpenCL driver on the target" OFF)

# Debian 12's libzip and OpenImageIO CMake configs reference binaries and paths that the -dev
# packages do not install; pkg-config works without them.
find_package(PkgConfig REQUIRED)
pkg_check_modules(OPENCL REQUIRED IMPORTED_TARGET OpenCL)
pkg_check_modules(CLBLAST REQUIRED IMPORTED_TARGET clblast)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
if(NOT NERFCL_LEAN)
  pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
endif()
find_package(nlohmann_json 3 REQUIRED)
find_package(cxxopts REQUIRED)
find_package(Threads REQUIRED)

# Each area lists its own sources, kernels and tests in files.cmake (explicit lists, no GLOB).
set(NERFCL_SOURCES "")
set(NERFCL_KERNELS "")
set(NERFCL_TESTS "")
set(NERFCL_TEST_AREAS "")  # ctest entries: one per area that has tests
set(NERFCL_BENCHES "")
set(NERFCL_APP_SOURCES "")
# Fragments, each owned by one module: cl, data, render (rays, samplers, compositing), nn (GEMM,
# layers, MLP, Adam), nn_io (encodings, loss), tune, train (trainer, eval, render commands), view
# (the browser viewer), mesh (isosurfaces, OpenVDB), capture (`nerfcl process`, COLMAP underneath).
set(NERFCL_FRAGMENTS src/cl/files.cmake src/data/files.cmake src/render/files.cmake src/nn/files.cmake
    src/nn/files_io.cmake src/cl/files_tune.cmake src/train/files.cmake src/render/files_occupancy.cmake
    src/nn/files_hash.cmake src/app/files_bench.cmake src/view/files.cmake src/distributed/files.cmake src/mesh/files.cmake
    src/capture/files.cmake)
if(NERFCL_LEAN)
  list(REMOVE_ITEM NERFCL_FRAGMENTS src/view/files.cmake src/mesh/files.cmake)
endif()
foreach(fragment IN LISTS NERFCL_FRAGMENTS)
  if(EXISTS "${CMAKE_SOURCE_DIR}/${fragment}")
    include("${CMAKE_SOURCE_DIR}/${fragment}")
  endif()
endforeach()
list(REMOVE_DUPLICATES NERFCL_TEST_AREAS)
if(NERFCL_LEAN)
  include(cmake/lean.cmake)  # trims the lists above to what the lean build has
endif()

add_library(nerfcl_core STATIC ${NERFCL_SOURCES})
target_include_directories(nerfcl_core PUBLIC include)
target_compile_definitions(nerfcl_core PUBLIC CL_HPP_TARGET_OPENCL_VERSION=120
                           CL_HPP_MINIMUM_OPENCL_VERSION=120 CL_TARGET_OPENCL_VERSION=120)
target_compile_options(nerfcl_core PUBLIC -Wall -Wextra)
target_link_libraries(nerfcl_core PUBLIC PkgConfig::OPENCL PkgConfig::LIBZIP nlohmann_json::nlohmann_json
                      Threads::Threads)
include(cmake/nerfcl_kernels.cmake)
nerfcl_embed_kernels(nerfcl_core ${NERFCL_KERNELS})
if(NERFCL_LEAN)
  nerfcl_lean_link(nerfcl_core)
else()
  target_link_libraries(nerfcl_core PUBLIC PkgConfig::CLBLAST PkgConfig::OIIO)
  nerfcl_embed_text(nerfcl_core src/view/web_assets.cpp ${NERFCL_WEB_PAGE_FILES})
  target_link_libraries(nerfcl_core PUBLIC PkgConfig::HTTPLIB ${NERFCL_MESH_LIBS} ${NERFCL_CAPTURE_LIBS})
endif()

# MPI (Open MPI from Debian) for data-parallel runs, in its own small library: only the executable and
# the MPI tests link it. Without it nerfcl still builds, and refuses to run under mpirun.
# (The CXX component is MPI's C API from C++; its deprecated C++ bindings are skipped.)
set(MPI_CXX_SKIP_MPICXX ON)
if(NOT NERFCL_LEAN)
  find_package(MPI COMPONENTS CXX)
endif()
add_library(nerfcl_mpi STATIC ${NERFCL_MPI_SOURCES})
target_link_libraries(nerfcl_mpi PUBLIC nerfcl_core)
if(MPI_CXX_FOUND)
  target_link_libraries(nerfcl_mpi PRIVATE MPI::MPI_CXX)
  target_compile_definitions(nerfcl_mpi PRIVATE NERFCL_WITH_MPI OMPI_SKIP_MPICXX MPICH_SKIP_MPICXX)
  find_program(NERFCL_MPIRUN NAMES mpirun mpiexec)
elseif(NOT NERFCL_LEAN)
  message(WARNING "MPI not found (apt-get install libopenmpi-dev openmpi-bin): nerfcl builds without data-parallel runs")
endif()

add_executable(nerfcl src/app/main.cpp ${NERFCL_APP_SOURCES})
target_link_libraries(nerfcl PRIVATE nerfcl_core nerfcl_mpi cxxopts::cxxopts)
target_compile_definitions(nerfcl PRIVATE NERFCL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
if(NERFCL_MPIRUN)
  target_compile_definitions(nerfcl PRIVATE NERFCL_MPIRUN="${NERFCL_MPIRUN}")
endif()
if(NERFCL_LEAN)
  nerfcl_lean_executable(nerfcl)
endif()

if(NERFCL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(NERFCL_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(NERFCL_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
