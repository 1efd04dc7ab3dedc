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
  warmup_epochs: 2   # lr x 1/2 in epoch 0 (the authors ramp over 5 of 15 epochs); 1 would mean no warm-up, and
                     # without it the authors' loss diverged (OSDCap 526 mm at 2 threads; 55.7 mm with this)
  milestones: [3]
