# One GoogleTest binary per test file (build_test is defined at the top level).
build_test(test_geometry.cpp awm_rollout)
build_test(test_comfort.cpp awm_rollout)
build_test(test_config.cpp awm_rollout)
build_test(test_dataset.cpp awm_rollout)
build_test(test_generator.cpp awm_rollout)
build_test(test_cli.cpp awm_rollout)
build_test(test_motion_tokens.cpp awm_rollout)
build_test(test_nuplan_metrics.cpp awm_rollout)
