# @package _global_
# What the README's main job runs: meaningful numbers on a 2-core CPU.
profile_name: default
dataset:
  window: 50
  stride: 50
model:
  gru_size: 64
  hidden: 128
  feed_mass_matrix: false
trainer:
  max_epochs: 4
  batch_size: 32
  warmup_epochs: 1
  milestones: [3]
