# Human3.6M (h36m-fetch processing) + TRACE outputs; paper protocol (appendix C). Set root to your copy.
name: h36m
root: ${oc.env:OSDBENCH_H36M_ROOT,data/h36m}
trace_root: ${.root}/trace
train_subjects: [S1, S5, S6, S7, S8]
test_subjects: [S9, S11]
exclude_actions: [Sitting, SittingDown]   # only actions with foot-ground contact
cameras: []                  # [] = every camera; the paper's ablation subset uses [60457274]
source_fps: 50.0
ik_iters: 400                # IK iterations fitting the GT q to the GT keypoints
seed: 0
fps: 25.0
window: 100
stride: 100
