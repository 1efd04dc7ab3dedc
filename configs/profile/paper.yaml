# @package _global_
# The paper's sizes and schedule (for GPUs and real data).
profile_name: paper
model:
  gru_size: 128
  hidden: 512
  feed_mass_matrix: true
trainer:
  max_epochs: 15
  batch_size: 64
  warmup_epochs: 5
  milestones: [10, 13]
