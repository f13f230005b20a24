# One GoogleTest binary per test file (build_test is defined at the top level),
# linked against the library it tests.
build_test(test_geometry.cpp awm_scenario)
build_test(test_comfort.cpp awm_scenario)
build_test(test_config.cpp awm_core)
build_test(test_progress.cpp awm_core)
build_test(test_dataset.cpp awm_scenario)
build_test(test_generator.cpp awm_scenario)
build_test(test_signal_ahead.cpp awm_scenario)
build_test(test_cli.cpp awm_core)
build_test(test_motion_tokens.cpp awm_rollout)
build_test(test_nuplan_metrics.cpp awm_sim)
build_test(test_closed_loop.cpp awm_planner)
build_test(test_token_planner.cpp awm_planner)
build_test(test_proposal_scorer.cpp awm_planner)
build_test(test_speed_smoothing.cpp awm_planner)
build_test(test_token_rollout.cpp awm_rollout)
build_test(test_agent_signals.cpp awm_rollout)
build_test(test_token_model.cpp awm_models)
build_test(test_flop_count.cpp awm_models)
build_test(test_pretrain.cpp awm_train)
build_test(test_dagger.cpp awm_train)
build_test(test_export.cpp awm_models)
build_test(test_host_allocator.cpp awm_core)
build_test(test_losses.cpp awm_losses)
build_test(test_stage_b_losses.cpp awm_losses)
build_test(test_threat_probe.cpp awm_adversary)
build_test(test_coalition_search.cpp awm_adversary)
build_test(test_coalition_pipeline.cpp awm_adversary)
build_test(test_finetune.cpp awm_train)
build_test(test_optimizer.cpp awm_train)
build_test(test_stage_a.cpp awm_train)
build_test(test_stage_b.cpp awm_train)

# Seeded mutation fuzzing of every reader (tests/fuzz/fuzz_readers.cpp): a
# bounded, deterministic pass per target; scripts/fuzz.sh runs longer ones
# under ASan + UBSan.
add_executable(awm_fuzz fuzz/fuzz_readers.cpp)
target_link_libraries(awm_fuzz PRIVATE awm_cli_config)
foreach(target scenes tokens checkpoint config)
  add_test(NAME fuzz_${target} COMMAND awm_fuzz --target ${target} --inputs 500 --seed 1)
  set_tests_properties(fuzz_${target} PROPERTIES TIMEOUT 300)
endforeach()

# kill -9 at a random point of each training stage, --resume, and the final
# checkpoints byte-identical to an uninterrupted run's (one trial per stage;
# scripts/crash_resume.sh N runs more).
add_test(NAME crash_resume COMMAND ${PROJECT_SOURCE_DIR}/scripts/crash_resume.sh 1 1)
set_tests_properties(crash_resume PROPERTIES TIMEOUT 1500 ENVIRONMENT "AWM_BIN=$<TARGET_FILE:awm>")

# The layering of DESIGN.md 2: no folder includes from a folder its library
# may not depend on, and the plain C++ folders include no torch.
find_package(Python3 COMPONENTS Interpreter REQUIRED)
add_test(NAME include_direction
         COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_include_direction.py ${PROJECT_SOURCE_DIR})

# scripts/seed_table.py (the over-seeds tables of docs/models.md) on hand-made CSVs.
add_test(NAME seed_table COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/test_seed_table.py)
# scripts/probe_table.py (the Table 6 / 13 rows of docs/stage_a.md, docs/stage_b.md) on hand-made probe metrics.
add_test(NAME probe_table COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/test_probe_table.py)
# scripts/compare_evals.py (paired per-type comparisons of docs/finetune.md) on hand-made CSVs.
add_test(NAME compare_evals COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/test_compare_evals.py)

# README's tree listing is every file git tracks (no build output committed).
add_test(NAME readme_tree_listing COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/tree_listing.py --check)
