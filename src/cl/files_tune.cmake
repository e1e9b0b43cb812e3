# tune: per-device CLBlast GEMM tuning (`nerfcl tune`), the GEMM benchmark (`nerfcl bench gemm`,
# bench/bench_gemm) and the `nerfcl bench <name>` registry.
list(APPEND NERFCL_SOURCES src/cl/gemm_tuning.cpp src/cl/gemm_shipped_tuning.cpp src/cl/tune_search.cpp
     src/cl/tune_measure.cpp)
list(APPEND NERFCL_TESTS tests/cl/test_gemm_tuning.cpp)
list(APPEND NERFCL_TEST_AREAS tune)
list(APPEND NERFCL_APP_SOURCES src/app/cmd_tune.cpp src/app/cmd_bench.cpp)
list(APPEND NERFCL_BENCHES bench/bench_gemm.cpp)

# OpenBLAS (optional, not in the lean build): the benchmark's reference. Debian's libopenblas-dev ships openblas.pc.
if(NOT NERFCL_LEAN)
  pkg_check_modules(OPENBLAS IMPORTED_TARGET openblas)
endif()
if(OPENBLAS_FOUND)
  set_property(SOURCE src/cl/tune_measure.cpp APPEND PROPERTY COMPILE_DEFINITIONS NERFCL_HAVE_CBLAS)
  set_property(SOURCE src/cl/tune_measure.cpp APPEND PROPERTY INCLUDE_DIRECTORIES ${OPENBLAS_INCLUDE_DIRS})
  # nerfcl_core does not exist yet while fragments are read: link it at the end of this directory.
  cmake_language(DEFER CALL target_link_libraries nerfcl_core PRIVATE PkgConfig::OPENBLAS)
  # The child process that times OpenBLAS with a BLAS user's environment (openblas_best_gflops).
  set_property(SOURCE src/cl/tune_measure.cpp APPEND PROPERTY COMPILE_DEFINITIONS
               NERFCL_BLAS_TIMER="${CMAKE_BINARY_DIR}/nerfcl_blas_timer")
  cmake_language(DEFER CALL nerfcl_add_blas_timer)
  function(nerfcl_add_blas_timer)
    add_executable(nerfcl_blas_timer bench/blas_timer.cpp)
    target_link_libraries(nerfcl_blas_timer PRIVATE nerfcl_core)
    set_target_properties(nerfcl_blas_timer PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}")
    add_dependencies(nerfcl nerfcl_blas_timer)
  endfunction()
else()
  message(STATUS "OpenBLAS not found: `nerfcl bench gemm` runs without the OpenBLAS column")
endif()

# Revision recorded in benchmark reports (as of configure time).
execute_process(COMMAND git rev-parse --short HEAD WORKING_DIRECTORY "${CMAKE_SOURCE_DIR}"
                OUTPUT_VARIABLE nerfcl_git_revision OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT nerfcl_git_revision)
  set(nerfcl_git_revision "unknown")
endif()
set_property(SOURCE src/cl/tune_measure.cpp APPEND PROPERTY COMPILE_DEFINITIONS
             NERFCL_GIT_REVISION="${nerfcl_git_revision}")
