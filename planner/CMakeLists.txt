# awm_planner: planners behind the closed-loop Planner interface (rule-based
# and learned), pretraining and GRPO fine-tuning of the learned planner.
awm_add_library(awm_planner
  SOURCES
    evaluation.cpp
    finetune.cpp
    grpo_trainer.cpp
    pretrain.cpp
    route_path.cpp
    rule_planners.cpp
    token_planner.cpp
  DEPS
    awm_losses
    awm_models
    awm_rollout)
