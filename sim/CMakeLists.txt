# awm_sim: closed-loop simulation: the Planner interface, log-replay /
# reactive / policy-hosted traffic, nuPlan metrics, the evaluation harness
# over splits, open-loop figures of world policies. Plain C++.
awm_add_library(awm_sim
  SOURCES
    agent_grid.cpp
    benchmarks.cpp
    closed_loop.cpp
    evaluation.cpp
    lane_route.cpp
    nuplan_metrics.cpp
    open_loop.cpp
    realism.cpp
    planner.cpp
    policy_host.cpp
    reactive_agents.cpp
  DEPS
    awm_rollout)
