# awm_train: the training algorithms (Algorithm 1's phases): next-token
# pretraining, GRPO fine-tuning of the reference planner, Stage A (the
# adversarial world model and its coalition search), Stage B (the robust
# planner against the frozen AWM).
awm_add_library(awm_train
  SOURCES
    benchmarks.cpp
    closed_loop_validation.cpp
    dagger.cpp
    finetune.cpp
    grpo_trainer.cpp
    optimizer.cpp
    pretrain.cpp
    stage_a.cpp
    stage_a_trainer.cpp
    stage_b.cpp
    stage_b_trainer.cpp
  DEPS
    awm_adversary
    awm_losses
    awm_planner)
