# train/: config, pipeline (coarse + fine), trainer, checkpoints, metrics, evaluation; and the
# train / eval / render commands.
list(APPEND NERFCL_SOURCES src/train/config.cpp src/train/checkpoint.cpp src/train/image_metrics.cpp
     src/train/orbit.cpp src/train/pipeline.cpp src/train/scene_device.cpp src/train/model_io.cpp
     src/train/evaluate.cpp src/train/metrics_log.cpp src/train/progress.cpp src/train/trainer.cpp
     src/train/depth_colormap.cpp src/train/field_factory.cpp src/train/step_profiler.cpp src/train/train_step.cpp src/nn/vanilla_field.cpp
     src/train/march_pass.cpp src/train/scene_scale.cpp src/train/run_description.cpp src/train/memory_plan.cpp src/train/pixel_permutation.cpp src/train/run_lock.cpp src/train/rank_sync.cpp src/train/model_cameras.cpp
     src/util/stop_signals.cpp src/util/test_hooks.cpp)
list(APPEND NERFCL_APP_SOURCES src/app/train_options.cpp src/app/session.cpp src/app/cmd_train.cpp
     src/app/cmd_eval.cpp src/app/cmd_render.cpp src/app/cmd_grid.cpp
     src/app/command_line.cpp)
list(APPEND NERFCL_TESTS tests/train/test_config.cpp tests/train/test_checkpoint.cpp tests/train/test_image_metrics.cpp
     tests/train/test_training.cpp tests/train/test_cli.cpp tests/train/test_kill_resume.cpp tests/train/test_scene_space.cpp
     tests/train/test_device_limits.cpp tests/train/test_model_cameras.cpp tests/train/test_scene_scale.cpp tests/train/test_memory_plan.cpp tests/train/test_pixel_permutation.cpp tests/train/test_disk_full.cpp
     tests/train/test_resume_device.cpp)
# skip: the empty-space-skipping pipeline (its own ctest area, so it runs beside the long train area).
list(APPEND NERFCL_TESTS tests/train/test_skip_empty.cpp tests/train/test_constant_image.cpp)
list(APPEND NERFCL_TEST_AREAS skip)
list(APPEND NERFCL_TEST_AREAS train)
list(APPEND NERFCL_BENCHES bench/bench_step.cpp)
