# mesh/: `nerfcl mesh`: a trained field's density on a lattice (device, occupancy-skipped), its isosurface by
# OpenVDB's volume-to-mesh, vertex colours, PLY/OBJ files and a rasterised preview.
find_path(NERFCL_OPENVDB_INCLUDE openvdb/openvdb.h REQUIRED)
find_library(NERFCL_OPENVDB_LIB openvdb REQUIRED)
find_library(NERFCL_TBB_LIB tbb REQUIRED)
find_library(NERFCL_IMATH_LIB NAMES Imath-3_1 Imath REQUIRED)  # OpenVDB's half type
set(NERFCL_MESH_LIBS ${NERFCL_OPENVDB_LIB} ${NERFCL_TBB_LIB} ${NERFCL_IMATH_LIB})
list(APPEND NERFCL_SOURCES src/mesh/triangle_mesh.cpp src/mesh/isosurface.cpp src/mesh/field_sampling.cpp
     src/mesh/mesh_preview.cpp)
list(APPEND NERFCL_APP_SOURCES src/app/cmd_mesh.cpp)
list(APPEND NERFCL_TESTS tests/mesh/test_isosurface.cpp tests/mesh/test_mesh_command.cpp)
list(APPEND NERFCL_TEST_AREAS mesh)
