# Smoke: the tiniest end-to-end run, for CI (seconds).
run:
  name: smoke
generate:
  output_dir: data/smoke
  seed: 7
  num_train: 54
  val14_per_type: 1
  test14_random_per_type: 1
  test14_hard_pool_per_type: 2
  interplan_per_template: 1
tokens:
  vocab_size: 128
  max_samples: 20000
model:
  hidden: 32
  heads: 4
  blocks: 1
  max_agents: 8
  max_polygons: 64
pretrain:
  steps: 4
  batch_scenes: 2
  warmup_steps: 2
  val_every: 2
  val_scenes: 4
  open_loop_scenes: 2
  checkpoint_every: 2
finetune:
  iterations: 2
  scenes_per_iteration: 2
  group_size: 2
  horizon_tokens: 8
  lr: 1.0e-4
  val_every: 1
  val_scenes: 2
  checkpoint_every: 1
stage_a:
  iterations: 2
  calibrator_iterations: 1
  scenes_per_iteration: 2
  samples: 2
  selector_warmup: 1
  val_every: 1
  val_scenes: 2
  checkpoint_every: 1
  coalition:
    horizon_tokens: 6
stage_b:
  iterations: 2
  scenes_per_iteration: 2
  group_size: 2
  horizon_tokens: 6
  alternating_warmup: 1
  val_every: 1
  val_scenes: 2
  val_samples: 1
  checkpoint_every: 1
  coalition:
    horizon_tokens: 6
