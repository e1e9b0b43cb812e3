# data/: conventions, .npy/.npz, image I/O (OpenImageIO), the scene loaders (npz, Blender, LLFF, transforms.json, COLMAP), export, info.
# NERFCL_DATA_SOURCES is also compiled on its own by fuzz/CMakeLists.txt (no OpenCL in this module).
set(NERFCL_DATA_SOURCES src/data/npy.cpp src/data/npz.cpp src/data/image_io.cpp src/data/image_ops.cpp
    src/data/loader_common.cpp src/data/scene.cpp src/data/scene_summary.cpp src/data/blender_loader.cpp
    src/data/llff_loader.cpp src/data/tiny_npz_loader.cpp src/data/transforms_loader.cpp
    src/data/colmap_model.cpp src/data/colmap_loader.cpp src/data/scene_export.cpp src/data/synthetic_scene.cpp
    src/data/scene_convert.cpp)
# The image back-end: OpenImageIO, or stb in the lean build (cmake/lean.cmake).
if(NERFCL_LEAN)
  list(APPEND NERFCL_DATA_SOURCES src/data/image_io_stb.cpp)
else()
  list(APPEND NERFCL_DATA_SOURCES src/data/image_io_oiio.cpp)
endif()
list(APPEND NERFCL_SOURCES ${NERFCL_DATA_SOURCES})
list(APPEND NERFCL_TESTS tests/data/test_conventions.cpp tests/data/test_npy_npz.cpp tests/data/test_image_io.cpp
     tests/data/test_loaders.cpp tests/data/test_loaders_npz_llff.cpp
     tests/data/test_loaders_captures.cpp tests/data/test_colmap_model.cpp tests/data/test_scenes.cpp)
list(APPEND NERFCL_TEST_AREAS data)
list(APPEND NERFCL_APP_SOURCES src/app/cmd_info.cpp src/app/cmd_export_scene.cpp src/app/cmd_make_scene.cpp)
