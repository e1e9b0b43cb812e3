# The lean build (-DNERFCL_LEAN=ON): what the portable benchmark bundle (bench/bundle.sh, docs/bundle.md)
# runs on a machine that has only an OpenCL driver. Included by CMakeLists.txt after the fragments: it trims
# their lists to the lean build's parts and defines how its targets link.
#   - no web viewer, no meshes (their fragments are not read), no MPI, no render: cmd_lean_refusals.cpp
#     registers each as a command that names the full build;
#   - images through Debian's header-only stb (src/data/image_io_stb.cpp; the full build uses OpenImageIO);
#   - CLBlast from Debian's static libclblast.a and libstdc++ linked statically (libgcc_s stays the
#     target's: the static unwinder of GCC 12 asks for glibc 2.35's _dl_find_object, the shared one does not);
#   - the kernel tests only (the areas below), which need no image files beyond PNG.
if(NERFCL_BUILD_FUZZ)
  message(FATAL_ERROR "the fuzz targets link OpenImageIO: build them in the full build (without -DNERFCL_LEAN=ON)")
endif()
find_path(NERFCL_STB_INCLUDE stb/stb_image.h REQUIRED)  # apt-get install libstb-dev
find_library(NERFCL_CLBLAST_STATIC NAMES libclblast.a REQUIRED)  # libclblast-dev

list(REMOVE_ITEM NERFCL_APP_SOURCES src/app/bench_scale.cpp src/app/cmd_render.cpp)
list(APPEND NERFCL_APP_SOURCES src/app/cmd_lean_refusals.cpp)

# The kernel tests (tests/cl, tests/nn, tests/render: their ctest areas below) and the image back-end's.
set(lean_tests "")
foreach(file IN LISTS NERFCL_TESTS)
  if(file MATCHES "^tests/(cl|nn|render)/" OR file STREQUAL "tests/data/test_image_io.cpp")
    list(APPEND lean_tests "${file}")
  endif()
endforeach()
set(NERFCL_TESTS ${lean_tests} tests/data/test_image_stb.cpp)
set(NERFCL_TEST_AREAS cl render occupancy nn nn_io hash tune)
# OpenImageIO's EXR and GIF cases are the full build's; the stb cases stand in for them.
set(NERFCL_LEAN_IMAGE_TEST_FILTER "[image_io]" "~EXR stores float values exactly"
    "~animated GIF has one subimage per frame and the frame rate")

# nerfcl_core: stb's include folder for the back-end, CLBlast's static library (its own OpenCL calls go to the
# ICD loader the core links anyway), the NERFCL_LEAN define that build_variant.h reads.
function(nerfcl_lean_link target)
  target_compile_definitions(${target} PUBLIC NERFCL_LEAN)
  target_compile_options(${target} PUBLIC -ffunction-sections -fdata-sections)
  target_include_directories(${target} PRIVATE ${NERFCL_STB_INCLUDE})
  target_include_directories(${target} PUBLIC ${CLBLAST_INCLUDE_DIRS})
  target_link_libraries(${target} PUBLIC ${NERFCL_CLBLAST_STATIC} PkgConfig::OPENCL)
endfunction()

# An executable of the bundle: libstdc++ inside it; unused sections dropped; once installed
# (bench/bundle.sh: cmake --install), it finds the bundle's libraries in ../lib. DT_RPATH (not RUNPATH), so
# that libzip's own dependencies are found there too.
function(nerfcl_lean_executable target)
  target_link_options(${target} PRIVATE -static-libstdc++ -Wl,--gc-sections -Wl,--disable-new-dtags)
  set_target_properties(${target} PROPERTIES INSTALL_RPATH "$ORIGIN/../lib")
  install(TARGETS ${target} RUNTIME DESTINATION bin)
endfunction()
