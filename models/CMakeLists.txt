# awm_models: the shared torch::nn template (world model and planner) and the
# tensors it reads. The only folder besides losses/ that includes torch.
awm_add_library(awm_models
  SOURCES
    checkpoint.cpp
    export.cpp
    host_allocator.cpp
    learned_policy.cpp
    model_inputs.cpp
    threads.cpp
    token_model.cpp
  DEPS
    awm_rollout
    "${TORCH_LIBRARIES}"
    fmt::fmt
    ${CMAKE_DL_LIBS})
target_include_directories(awm_models SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
