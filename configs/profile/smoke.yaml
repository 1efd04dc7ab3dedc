# @package _global_
# Tiny sizes for tests: a whole sweep in well under 3 minutes on CPU.
defaults:
  - override /dataset: synthetic   # the smoke profile's data (generated in code: small, no asset to read)

profile_name: smoke
dataset:
  n_subjects: 3               # synthetic only; a real dataset keeps its own subject splits
  n_test_subjects: 1
  clips_per_family: 1
  clip_seconds: 4.0
  window: 40
  stride: 40
model:
  gru_size: 16
  hidden: 32
  feed_mass_matrix: false
trainer:
  max_epochs: 1
  batch_size: 8
  warmup_epochs: 0
  milestones: [10]
