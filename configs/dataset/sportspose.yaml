# SportsPose + TRACE outputs; the paper's protocol (appendix C): fine-tune on 7 subjects, evaluate on 3.
# Set root to the folder holding data/; check it with `osdbench data check dataset=sportspose`.
defaults:
  - ik_feet: default
  - _self_

name: sportspose
root: ${oc.env:OSDBENCH_SPORTSPOSE_ROOT,data/sportspose}
session: indoors
trace_root: ${.root}/TRACE_results
# tried in order; fields: root trace_root session subject recording activity camera index
trace_patterns:
  - "{trace_root}/{session}/{subject}/{recording}/CAM{camera}_rotated_video_{index}.avi.npz"   # the authors'
  - "{trace_root}/{session}/{subject}/{recording}.npz"
trace_track: auto
trace_thorax: authors
trace_video_rotated: true    # TRACE ran on the right view rotated upright (calib numtimesrot90clockwise)
camera_index: 3              # the right view (the official loader's index for indoor S00-S14)
train_subjects: [S02, S03, S05, S06, S07, S08, S09]
test_subjects: [S12, S13, S14]
recordings: [jump0000, jump0001, jump0002, jump0003, jump0004, throw_baseball0005, throw_baseball0006,
             throw_baseball0007, throw_baseball0008, throw_baseball0009, soccer0010, soccer0011, soccer0012,
             soccer0013, soccer0014, volley0015, volley0016, volley0017, volley0018, volley0019, tennis0020,
             tennis0021, tennis0022, tennis0023, tennis0024]
# Time: each recording's own clock (<recording>_timing.pkl, times_ms of camera_index) when it has one;
# source_fps only for recordings without it (90 Hz: the official loader's rate). The authors read the data as
# 50 Hz keeping the odd frames: dataset.timing=source_fps dataset.source_fps=50 reproduces that.
timing: timestamps           # timestamps | source_fps
source_fps: 90.0
decimation_offset: 1
allow_missing: false
align: recording
ik_iters: 400
seed: 0
fps: 25.0
window: 100
stride: 100
