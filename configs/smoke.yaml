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
