# Human3.6M (h36m-fetch processing) + TRACE outputs; the paper's protocol (appendix C) as the authors'
# data_gen.py builds it. Set root to your copy; `osdbench data check dataset=h36m` lists what is there.
defaults:
  - ik_feet: default
  - _self_

name: h36m
root: ${oc.env:OSDBENCH_H36M_ROOT,data/h36m}
metadata: ${.root}/metadata.xml          # cameras (and video names); else the authors' camera_h36m.npy
camera_npy: ${.root}/camera_h36m.npy
trace_root: ${.root}/TRACE_results
# tried in order; fields: root trace_root subject action subaction camera video (video needs metadata.xml)
trace_patterns:
  - "{trace_root}/{subject}/{action}-{subaction}/{camera}.npz"     # the authors' layout
  - "{trace_root}/{subject}/{video}.npz"                          # TRACE's own naming: "Walking 1.60457274.mp4.npz"
  - "{trace_root}/{subject}/{action}-{subaction}.{camera}.npz"
trace_track: auto            # auto = the track with the most detections, or a track id
trace_thorax: authors        # authors: our thorax <- SMPL spine3 (spine2 dropped); compose: spine2 * spine3
pose_field: pose/3d-univ     # the authors'; pose/3d keeps the subject's own bone lengths
train_subjects: [S1, S5, S6, S7, S8]
test_subjects: [S9, S11]
actions: [Directions, Discussion, Greeting, Posing, TakingPhoto, Purchases, Waiting, Walking, WalkingDog,
          WalkingTogether]
subactions: [1, 2]           # the authors' ablation subset (paper Tables 3-5) uses [1]
train_cameras: [54138969, 55011271, 58860488, 60457274]   # the authors' ablation setting: [60457274]
test_cameras: [60457274]
source_fps: 50.0
decimation_offset: 1         # 50 -> 25 Hz keeping the odd 0-based frames, as the authors
allow_missing: false         # true: skip recordings whose files are missing or bad (with a warning)
align: recording             # whole recordings aligned at their first frame, then cut into windows
ik_iters: 400                # IK iterations fitting the GT q to the GT keypoints
seed: 0
fps: 25.0
window: 100
stride: 100
