# awm_planner: planners behind the closed-loop Planner interface. Rule-based
# planners now; the learned token planner and its fine-tuning join later.
awm_add_library(awm_planner
  SOURCES
    evaluation.cpp
    pretrain.cpp
    route_path.cpp
    rule_planners.cpp
    token_planner.cpp
  DEPS
    awm_models
    awm_rollout)
