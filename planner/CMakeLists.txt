# awm_planner: planners behind the closed-loop Planner interface: IDM,
# PDM-Closed-style (and its proposal scoring), the learned TokenPlanner, and planners built from a
# spec string (idm, ckpt:PATH, ts:PATH).
awm_add_library(awm_planner
  SOURCES
    planner_spec.cpp
    proposal_scorer.cpp
    route_path.cpp
    rule_planners.cpp
    speed_smoothing.cpp
    token_planner.cpp
  DEPS
    awm_models
    awm_sim)
