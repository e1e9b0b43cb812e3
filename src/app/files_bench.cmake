# bench: `nerfcl bench quality` (the time-against-error study), `nerfcl bench step` / `kernels`
# (their code in bench/, shared with the standalone bench_step / bench_kernels), the result metadata
# every benchmark records, and the SVG plots. The testable parts and the shared benchmark bodies go
# into the core library (the tests and the standalone benchmarks link only that).
list(APPEND NERFCL_SOURCES src/app/bench_metadata.cpp src/app/svg_plot.cpp src/app/quality_study.cpp
     bench/bench_step_main.cpp bench/step_roofline.cpp bench/step_dump.cpp bench/bench_kernels_main.cpp)
list(APPEND NERFCL_APP_SOURCES src/app/bench_quality.cpp src/app/bench_suite.cpp src/app/bench_all.cpp)
list(APPEND NERFCL_TESTS tests/app/test_svg_plot.cpp tests/app/test_quality.cpp tests/app/test_bench_merge.cpp)
list(APPEND NERFCL_TEST_AREAS bench)
# bench_step finds configs/ and data/ in the source tree when run from elsewhere.
set_property(SOURCE bench/bench_step_main.cpp APPEND PROPERTY COMPILE_DEFINITIONS
             NERFCL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
# `nerfcl bench report` (the README's results table from the bench/results/ records) and the docs' tests:
# the README's table against the records, and every `nerfcl` command line of the README through its parser.
list(APPEND NERFCL_SOURCES src/app/results_report.cpp)
list(APPEND NERFCL_APP_SOURCES src/app/bench_report.cpp)
list(APPEND NERFCL_TESTS tests/app/test_bench_report.cpp tests/app/test_readme_commands.cpp)
list(APPEND NERFCL_TEST_AREAS docs)
