# awm_adversary: the adversarial world model of Stage A (paper Sec. 3.1-3.2,
# App. B.2). Empty until Stage A lands: an interface library so that the
# dependency direction (models, rollout, losses <- awm <- train) is fixed now.
add_library(awm_adversary INTERFACE)
target_link_libraries(awm_adversary INTERFACE awm_losses awm_models)
