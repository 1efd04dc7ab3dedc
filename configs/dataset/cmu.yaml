# Real CMU motion capture retargeted to the proxy (shipped in the package: osdbench/data/assets), split by
# CMU subject as Human3.6M is (no subject in two splits); `osdbench data show dataset=cmu` lists the clips.
defaults:
  - ik_feet: default
  - _self_

name: cmu
seed: 0
fps: 25.0
window: 100
stride: 50
align: recording            # the paper's protocol: whole recording aligned at frame 0, then cut into windows;
                             # window: each window aligned at its own first frame (hides drift)
# split units: a CMU subject, or a group recorded together (60+61: the salsa couple); the rest train
test_subjects: ["127", "131", "5", "94", "acrnn-martial"]
val_subjects: ["1", "143", "6", "7"]
evaluate_on: test            # test | val: the validation subjects are evaluated and the test subjects dropped
test_clips: null             # a list of clip names overrides the subject split: those test, all others train
train_draws: 1               # independent observation draws per training clip (each its own sequence)
draw_schedule: all           # all: every draw in each epoch | per_epoch: epoch e trains on draw e mod train_draws
                             # (a fresh noise realisation each epoch: nothing to memorise; reports/root_diagnosis.md)
eval_draws: 1                # observation draws per evaluation clip: one draw of the 20 validation windows moves a
                             # row's GRP ratio from 0.91 to 1.08 (docs/results.md); 5 for choosing on global error
calibration_every: 1         # `osdbench data calibrate dataset=cmu` scores every k-th training clip, whole (1: all)
# retargeting (`osdbench data retarget-cmu`): the IK and the exclusion rules of reports/cmu_retargeting.md
ik_iters: 400
max_residual_mm: 30.0        # a clip whose mean keypoint residual after the fit exceeds this is excluded
max_below_floor_mm: 30.0   # ... or whose lowest foot point is deeper below the floor in 5 % of its frames
max_airborne_s: 1.0          # ... or whose feet are all > 15 cm off the floor for longer (climbing, steps)
