# Benchmarks: standalone executables linking the core library (NERFCL_BENCHES lists their sources).
foreach(file IN LISTS NERFCL_BENCHES)
  get_filename_component(name "${file}" NAME_WE)
  add_executable(${name} "${CMAKE_SOURCE_DIR}/${file}")
  target_link_libraries(${name} PRIVATE nerfcl_core)
  target_compile_definitions(${name} PRIVATE NERFCL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endforeach()
