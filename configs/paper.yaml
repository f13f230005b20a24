# Paper scale: nuPlan-sized evaluation splits (Val14 ~ 80 scenes per type)
# and a large training set. Expect tens of GB on disk.
run:
  name: paper
generate:
  output_dir: data/paper
  seed: 20261213
  num_train: 100000
  val14_per_type: 80
  test14_random_per_type: 20
  test14_hard_pool_per_type: 500
  interplan_per_template: 10
tokens:
  vocab_size: 1024
  max_samples: 500000
model:            # Plan-R1's size
  hidden: 128
  heads: 8
  blocks: 6
pretrain:
  steps: 20000
  batch_scenes: 8
  lr: 1.0e-3
  warmup_steps: 500
  val_every: 1000
  val_scenes: 280
  checkpoint_every: 500
finetune:         # Plan-R1's GRPO settings
  iterations: 5000
  scenes_per_iteration: 16
  group_size: 4
  lr: 4.0e-6
  val_every: 250
  val_scenes: 280
  checkpoint_every: 250
