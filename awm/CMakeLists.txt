# awm_adversary: the adversarial world model of Stage A (paper Sec. 3.1-3.2,
# App. B.2): the background probe's threat scores, the proposal pool and the
# learned coalition search (selector, pair ranker, calibrator) so far;
# models, rollout, losses <- awm <- train.
awm_add_library(awm_adversary
  SOURCES
    awm_checkpoint.cpp
    coalition_pipeline.cpp
    coalition_search.cpp
    threat_probe.cpp
  DEPS
    awm_losses
    awm_models)
