# Quickstart: a few thousand training scenes and every evaluation split,
# generated in well under a minute on 2 cores.
run:
  name: quickstart
generate:
  output_dir: data/quickstart
  seed: 20261213
  num_train: 3000
  val14_per_type: 20
  test14_random_per_type: 20
  test14_hard_pool_per_type: 200
  interplan_per_template: 10
tokens:
  vocab_size: 256
model:
  hidden: 64
  heads: 4
  blocks: 2
  max_agents: 24
  max_polygons: 128
pretrain:
  steps: 240
  batch_scenes: 4
  lr: 2.0e-3
  warmup_steps: 20
  val_every: 60
  val_scenes: 32
  open_loop_scenes: 8
  checkpoint_every: 60
finetune:
  iterations: 80
  scenes_per_iteration: 4
  group_size: 4
  lr: 1.0e-4
  val_every: 20
  val_scenes: 28
  checkpoint_every: 20
stage_a:
  iterations: 20
  calibrator_iterations: 10
  scenes_per_iteration: 6
  samples: 3
  selector_warmup: 5
  val_every: 10
  val_scenes: 28
  checkpoint_every: 5
stage_b:    # reads the experiment's grpo/best.pt, stage-a/awm.pt and world/
  iterations: 12
  scenes_per_iteration: 4
  group_size: 4
  val_every: 6
  val_scenes: 14
  checkpoint_every: 3
