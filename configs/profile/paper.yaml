# @package _global_
# The paper's sizes and schedule (for GPUs and real data).
profile_name: paper
model:
  gru_size: 128
  hidden: 512
  feed_mass_matrix: true
  initial_state: learned      # the authors' learned start (main.py): its maps move at most ~lr a step, so they
  initial_velocity: learned   # need the paper's ~2,000 steps (inside the default profile's 80 they stay near their
                              # start; docs/results.md, "How the loop starts")
trainer:
  max_epochs: 15
  batch_size: 64
  warmup_epochs: 5
  milestones: [10, 13]
