# SportsPose + TRACE outputs; paper protocol (appendix C): fine-tune on 7 subjects, evaluate on 3.
name: sportspose
root: ${oc.env:OSDBENCH_SPORTSPOSE_ROOT,data/sportspose}
trace_root: ${.root}/trace
train_subjects: [S02, S03, S05, S06, S07, S08, S09]
test_subjects: [S12, S13, S14]
up_axis: z
source_fps: 50.0
ik_iters: 400
seed: 0
fps: 25.0
window: 100
stride: 100
