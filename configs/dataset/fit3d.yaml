# Fit3D + TRACE outputs; the paper's protocol (appendix C) as the authors' data_gen.py builds it.
# Set root to the folder holding the subject folders (Fit3D's train/); check it with `osdbench data check dataset=fit3d`.
defaults:
  - ik_feet: default
  - _self_

name: fit3d
root: ${oc.env:OSDBENCH_FIT3D_ROOT,data/fit3d}
trace_root: ${.root}/../TRACE_results    # the authors' data_gen.py: fit3d/TRACE_results beside train/
# tried in order; fields: root trace_root subject action camera
trace_patterns:
  - "{trace_root}/{subject}/{camera}/{action}/{action}.mp4.npz"    # the authors' layout
  - "{trace_root}/{subject}/{camera}/{action}.mp4.npz"             # TRACE's own naming
  - "{trace_root}/{subject}/{action}.{camera}.npz"
  - "{root}/TRACE_results/{subject}/{camera}/{action}/{action}.mp4.npz"   # inside train/
  - "{root}/TRACE_results/{subject}/{camera}/{action}.mp4.npz"
trace_track: auto
trace_thorax: authors
train_subjects: [s03, s04, s05, s07, s08, s10]
test_subjects: [s09, s11]
camera: 60457274
actions: [band_pull_apart, barbell_dead_row, barbell_row, barbell_shrug, clean_and_press, deadlift, drag_curl,
          dumbbell_biceps_curls, dumbbell_curl_trifecta, dumbbell_hammer_curls, dumbbell_high_pulls,
          dumbbell_overhead_shoulder_press, dumbbell_reverse_lunge, dumbbell_scaptions,
          neutral_overhead_shoulder_press, one_arm_row, overhead_extension_thruster, overhead_trap_raises,
          side_lateral_raise, squat, standing_ab_twists, w_raise, walk_the_box, warmup_2, warmup_3, warmup_4,
          warmup_5, warmup_6, warmup_7, warmup_8, warmup_9, warmup_10, warmup_11, warmup_12, warmup_13, warmup_14,
          warmup_15, warmup_16, warmup_17, warmup_18, warmup_19]
up_axis: z                   # z, y or -z: the up axis of the dataset's world frame
source_fps: 50.0
decimation_offset: 1
allow_missing: false
align: recording
ik_iters: 400
seed: 0
fps: 25.0
window: 100
stride: 100
