# Standard: the configuration reported numbers come from (issue 13). World
# model, planner and GRPO reference train in about 40 minutes on 2 cores
# (Stage A about 20 more),
# on twice quickstart's training suite (validation does not overfit: every
# training scene is seen about once). scripts/standard.sh SEED runs the whole
# chain for one seed and resumes an interrupted stage.
run:
  name: standard
generate:
  output_dir: data/standard
  seed: 20261213
  num_train: 6000
  val14_per_type: 20
  test14_random_per_type: 20
  test14_hard_pool_per_type: 200
  interplan_per_template: 10
  max_attempts: 40   # a few of 6,000 training seeds need more than 12 draws
tokens:
  vocab_size: 256
model:
  hidden: 64
  heads: 4
  blocks: 2
  max_agents: 24
  max_polygons: 128
pretrain:
  steps: 1000
  batch_scenes: 4
  lr: 2.0e-3
  warmup_steps: 50
  val_every: 250
  val_scenes: 64
  open_loop_scenes: 16
  checkpoint_every: 100
  map_along_ego_path: true  # the road along the ego's whole logged path (its later steps saw none)
finetune:   # reads the seed's planner/ and world/ (runs/standard-s<SEED>/)
  iterations: 40
  scenes_per_iteration: 4
  group_size: 4
  lr: 1.0e-4
  val_every: 20
  val_scenes: 280  # all of val14: on 28 scenes seed 1's iteration 40 led 86.13 to 83.36, on all 280 it trails 77.78 to 81.90 (stop 42)
  checkpoint_every: 10
stage_a:    # reads the seed's world/ and grpo/best.pt
  iterations: 60
  calibrator_iterations: 20
  scenes_per_iteration: 6
  samples: 3
  selector_warmup: 10
  val_every: 20
  val_scenes: 140  # on 28 scenes Stage I kept iteration 0 (the untrained host) in all three credit runs of seed 3 and in seed 2's broadcast run (stop 43)
  checkpoint_every: 10
eval:
  replan_interval: 5
  stopping_check: true  # the learned planners' reported form; validations plan so too
  braking_forecasts: true  # braking agents forecast braking on (stop 34: +3.46 +- 1.93 on seed 3)
  planned_history: true  # the models see the ego's past as planned (stop 39: +2.76 +- 1.20 over 3 seeds)
  plan_smoothing: 0.3  # the followed plan re-timed for the tracker (stop 40); 0.3 over 0.1 by the 3-seed val14 mean (stop 41: +0.65 +- 1.10, inside its interval)
stage_b:    # reads the seed's grpo/best.pt, stage-a/awm.pt and world/
  iterations: 40
  scenes_per_iteration: 4
  group_size: 4
  val_every: 20
  val_scenes: 56  # best.pt: 28 scenes kept the reference where iteration 40 gained
  checkpoint_every: 10
