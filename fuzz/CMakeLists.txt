# libFuzzer targets for the data module's parsers (see fuzz/README.md). Configured only with
# -DNERFCL_BUILD_FUZZ=ON and clang; the data sources are compiled again here with the sanitizers.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "NERFCL_BUILD_FUZZ=ON needs clang: configure with -DCMAKE_CXX_COMPILER=clang++")
endif()
set(fuzz_compile_flags -g -O1 -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined
    -fno-sanitize-recover=undefined)
set(fuzz_data_sources "")
foreach(file IN LISTS NERFCL_DATA_SOURCES)
  list(APPEND fuzz_data_sources "${CMAKE_SOURCE_DIR}/${file}")
endforeach()
# The viewer's request parser has no OpenCL dependency either: it joins the data sources.
list(APPEND fuzz_data_sources "${CMAKE_SOURCE_DIR}/src/view/frame_request.cpp")
add_library(nerfcl_data_fuzz STATIC ${fuzz_data_sources})
target_include_directories(nerfcl_data_fuzz PUBLIC "${CMAKE_SOURCE_DIR}/include")
target_compile_options(nerfcl_data_fuzz PUBLIC ${fuzz_compile_flags})
target_link_options(nerfcl_data_fuzz PUBLIC -fsanitize=address,undefined)
target_link_libraries(nerfcl_data_fuzz PUBLIC PkgConfig::LIBZIP PkgConfig::OIIO nlohmann_json::nlohmann_json
                      Threads::Threads)
foreach(target fuzz_npy fuzz_npz fuzz_blender_json fuzz_transforms_json fuzz_colmap fuzz_png fuzz_frame_request)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE nerfcl_data_fuzz)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
# Writes the seed corpora (small valid inputs) into fuzz/corpus/<target>/.
add_executable(fuzz_make_seeds make_seeds.cpp)
target_link_libraries(fuzz_make_seeds PRIVATE nerfcl_data_fuzz)
