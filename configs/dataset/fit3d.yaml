# Fit3D + TRACE outputs; paper protocol (appendix C). Set root to your copy.
name: fit3d
root: ${oc.env:OSDBENCH_FIT3D_ROOT,data/fit3d}
trace_root: ${.root}/trace
train_subjects: [s03, s04, s05, s07, s08, s10]
test_subjects: [s09, s11]
exclude_actions: []
camera: 50591643
up_axis: z                   # z or y: the up axis of the dataset's world frame
source_fps: 50.0
ik_iters: 400
seed: 0
fps: 25.0
window: 100
stride: 100
