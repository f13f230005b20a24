# awm_rollout: the common rollout interface (paper Eq. 1): motion tokens, the
# transition Gamma, token policies with role tables, the batched rollout()
# and its record, utilities and rewards. Plain C++.
awm_add_library(awm_rollout
  SOURCES
    benchmarks.cpp
    agent_signals.cpp
    at_fault.cpp
    motion_tokens.cpp
    token_feasibility.cpp
    token_rollout.cpp
    utility.cpp
  DEPS
    awm_scenario)
