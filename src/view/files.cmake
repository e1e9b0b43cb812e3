# view/: `nerfcl view`, the browser viewer: frame requests, the live model, the frame service, the HTTP
# server (cpp-httplib) and the page it serves (src/view/page/, embedded as raw strings at build time).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
list(APPEND NERFCL_SOURCES src/view/frame_request.cpp src/view/live_model.cpp src/view/frame_service.cpp
     src/view/web_server.cpp src/view/web_assets.cpp)
list(APPEND NERFCL_APP_SOURCES src/app/cmd_view.cpp src/app/bench_view.cpp)
list(APPEND NERFCL_TESTS tests/view/test_frame_request.cpp tests/view/test_view_server.cpp
     tests/view/viewer_fixture.cpp tests/view/devtools_pipe.cpp tests/view/test_view_browser.cpp tests/view/test_view_load.cpp)
list(APPEND NERFCL_TEST_AREAS view)
set(NERFCL_WEB_PAGE_FILES src/view/page/index.html src/view/page/viewer.js)
