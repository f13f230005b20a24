# awm_losses: pure loss functions on tensors (next-token cross-entropy and
# departure weights, GRPO advantages, clipped
# surrogate, KL estimator, counterfactual credit, regret-CVaR weights,
# retention margin, safety duals), shared by reference fine-tuning, Stage A and
# Stage B. Depends only on LibTorch.
awm_add_library(awm_losses
  SOURCES
    counterfactual_credit.cpp
    grpo.cpp
    next_token_loss.cpp
    regret_cvar.cpp
    safety_duals.cpp
  DEPS
    "${TORCH_LIBRARIES}")
target_include_directories(awm_losses SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
