# The Catch2 suite: one executable, one OpenCL context per process. ctest runs it once per area tag
# (not once per test case, as catch_discover_tests would: each process rebuilds its OpenCL programs,
# which costs seconds on PoCL).
find_package(Catch2 2 REQUIRED)
set(test_sources "")
foreach(file IN LISTS NERFCL_TESTS)
  list(APPEND test_sources "${CMAKE_SOURCE_DIR}/${file}")
endforeach()
add_executable(nerfcl_tests main.cpp support/test_context.cpp support/tiny_network.cpp ${test_sources})
target_include_directories(nerfcl_tests PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
target_link_libraries(nerfcl_tests PRIVATE nerfcl_core Catch2::Catch2)
target_compile_definitions(nerfcl_tests PRIVATE NERFCL_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                           NERFCL_SHARED_DATA_DIR="${CMAKE_SOURCE_DIR}/../shared/data")

foreach(area IN LISTS NERFCL_TEST_AREAS)
  add_test(NAME ${area} COMMAND nerfcl_tests "[${area}]" --durations yes)
  set_tests_properties(${area} PROPERTIES TIMEOUT 1800)
endforeach()
if(NERFCL_LEAN)  # the bundle's test binary (cmake/lean.cmake) and its image back-end's cases
  nerfcl_lean_executable(nerfcl_tests)
  add_test(NAME image_io COMMAND nerfcl_tests ${NERFCL_LEAN_IMAGE_TEST_FILTER} --durations yes)
endif()
# Small work-group limits, as many GPUs have: the areas whose kernels run in fixed groups (scans, loss
# and grid reductions, rays, Adam, compositing, the march, the hash table) again under
# NERFCL_MAX_WORK_GROUP (cl/device.h) of 32 and of 48, which is no power of two. Each kernel must adapt
# to the limit or refuse it by name.
set(NERFCL_FIXED_GROUP_FILTER "[scan],[loss],[occupancy],[rays],[adam],[composite],[march],[hash]~[fit]")
foreach(limit IN ITEMS 32 48)
  add_test(NAME work_group_${limit} COMMAND nerfcl_tests "${NERFCL_FIXED_GROUP_FILTER}" --durations yes)
  set_tests_properties(work_group_${limit} PROPERTIES ENVIRONMENT "NERFCL_MAX_WORK_GROUP=${limit}" TIMEOUT 1200)
endforeach()
# A fresh build has no ctest timing history: start the long areas first (seconds measured here), so
# `ctest -j2` does not end with one of them running alone.
foreach(entry IN ITEMS "distributed=299" "train=221" "skip=151" "view=119")
  string(REGEX REPLACE "=.*" "" name "${entry}")
  string(REGEX REPLACE "^[^=]*=" "" cost "${entry}")
  if(TEST ${name})
    set_tests_properties(${name} PROPERTIES COST ${cost})
  endif()
endforeach()
# Tests of the executable itself (CLI errors, end-to-end runs) use the binary's path.
target_compile_definitions(nerfcl_tests PRIVATE NERFCL_BINARY="$<TARGET_FILE:nerfcl>")
add_dependencies(nerfcl_tests nerfcl)

# Data-parallel runs under a real mpirun (oversubscribed on a small machine; root allowed, as CI runs as
# root): the collectives and gradient sums in their own MPI test binary on 3 ranks, and the end-to-end
# two-rank runs ([mpi_e2e], in the main binary) through the nerfcl executable.
set(NERFCL_MPI_LAUNCH "")
if(MPI_CXX_FOUND AND NERFCL_MPIRUN)
  set(NERFCL_MPI_LAUNCH "env OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 ${NERFCL_MPIRUN} --oversubscribe --bind-to none")
  add_executable(nerfcl_mpi_tests "${CMAKE_SOURCE_DIR}/tests/distributed/test_mpi_collectives.cpp" support/test_context.cpp
                                  support/tiny_network.cpp)
  target_include_directories(nerfcl_mpi_tests PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
  target_link_libraries(nerfcl_mpi_tests PRIVATE nerfcl_mpi nerfcl_core Catch2::Catch2)
  target_compile_definitions(nerfcl_mpi_tests PRIVATE NERFCL_SOURCE_DIR="${CMAKE_SOURCE_DIR}" NERFCL_BINARY="$<TARGET_FILE:nerfcl>")
  add_test(NAME mpi_collectives COMMAND ${NERFCL_MPIRUN} --oversubscribe --bind-to none -np 3
                                        $<TARGET_FILE:nerfcl_mpi_tests>)
  set_tests_properties(mpi_collectives PROPERTIES TIMEOUT 600
                       ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
endif()
# Empty without MPI: the [mpi_e2e] tests then fail, saying so (install-deps installs Open MPI).
target_compile_definitions(nerfcl_tests PRIVATE NERFCL_MPI_LAUNCH="${NERFCL_MPI_LAUNCH}")

# The strict-device lane: kernel-level areas and a few training steps on Oclgrind (when installed),
# labelled "strict" so `ctest -LE strict` is the PoCL suite and `ctest -L strict` the lane.
find_program(NERFCL_OCLGRIND oclgrind)
# The resume test moves a run onto Oclgrind (tests/train/test_resume_device.cpp); empty when not found.
if(NERFCL_OCLGRIND)
  target_compile_definitions(nerfcl_tests PRIVATE NERFCL_OCLGRIND="${NERFCL_OCLGRIND}")
else()
  target_compile_definitions(nerfcl_tests PRIVATE NERFCL_OCLGRIND="")
endif()
if(NERFCL_OCLGRIND AND NOT NERFCL_LEAN)
  # Left to PoCL: the Linear/MLP cases, the fitting runs and all but one training run (each builds and
  # simulates several CLBlast GEMM kernels, minutes per case); the layers run on Oclgrind inside
  # strict_step, ten whole training steps of a small hash model ([strict-step]).
  set(strict_filters "cl=[cl]" "render=[render]" "occupancy=[occupancy]"
                     "nn=[nn]~[linear]~[mlp]~[gradcheck]~[train],[nn_io]" "hash=[hash]~[fit]"
                     "skip=[skip]~[e2e]~[resume]" "step=[strict-step]"
                     "limits=[strict-render]")
  foreach(entry IN LISTS strict_filters)
    string(REGEX REPLACE "=.*" "" name "${entry}")
    string(REGEX REPLACE "^[^=]*=" "" filter "${entry}")
    add_test(NAME strict_${name} COMMAND "${CMAKE_SOURCE_DIR}/tests/strict_lane.sh" "${NERFCL_OCLGRIND}"
                                         $<TARGET_FILE:nerfcl_tests> "${filter}")
    set_tests_properties(strict_${name} PROPERTIES LABELS strict TIMEOUT 1200)
  endforeach()
endif()
