# capture/: `nerfcl process`: photos or a video in, a nerfstudio-layout scene out, by Debian's COLMAP (and
# ffmpeg) run as child processes; the similarity alignment that compares the poses with known ones.
if(NERFCL_LEAN)
  return()  # the lean benchmark bundle trains and measures; it does not make scenes
endif()
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET sqlite3)  # COLMAP's database, read for the counts
set(NERFCL_CAPTURE_LIBS PkgConfig::SQLITE3)
list(APPEND NERFCL_SOURCES src/capture/child_process.cpp src/capture/similarity.cpp src/capture/sharpness.cpp
     src/capture/colmap_log.cpp src/capture/colmap_database.cpp src/capture/colmap_stages.cpp
     src/capture/capture_transforms.cpp src/capture/image_inputs.cpp src/capture/video_frames.cpp
     src/capture/scene_folder.cpp src/capture/process.cpp)
list(APPEND NERFCL_APP_SOURCES src/app/cmd_process.cpp src/app/cmd_compare_poses.cpp)
list(APPEND NERFCL_TESTS tests/capture/textured_room.cpp tests/capture/test_similarity.cpp tests/capture/test_capture_units.cpp
     tests/capture/test_process.cpp)
list(APPEND NERFCL_TEST_AREAS capture)
