# awm_models: the shared torch::nn template (world model and planner), its
# config, the tensors it reads, learned and scripted token policies,
# checkpoints, TorchScript export and the FLOP count.
awm_add_library(awm_models
  SOURCES
    benchmarks.cpp
    checkpoint.cpp
    export.cpp
    flop_count.cpp
    learned_policy.cpp
    model_config.cpp
    model_inputs.cpp
    threads.cpp
    token_log_probs.cpp
    token_model.cpp
  DEPS
    awm_rollout
    "${TORCH_LIBRARIES}"
    fmt::fmt
    ${CMAKE_DL_LIBS})
target_include_directories(awm_models SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
