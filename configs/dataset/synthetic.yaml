# The embedded default: deterministic synthetic motions of the proxy character + a TRACE-like observation.
name: synthetic
seed: 0
fps: 25.0
window: 100
stride: 100
n_subjects: 8
n_test_subjects: 2
test_subjects: ${last_subjects:${.n_subjects},${.n_test_subjects}}   # the last ones: [6, 7]
clips_per_family: 6          # per subject and motion family
clip_seconds: 8.0
families: [walk, squat, lunge, jump, arms, stand]
bone_scale_sd: 0.04          # subject bone scale 1 + this x N(0, 1) clipped at ±2.5 SD (adult stature SD ≈ 4 %:
                             # ~7 cm of ~170 cm in anthropometric surveys)
align: recording            # the paper's protocol: whole recording aligned at frame 0, then cut into windows;
                             # window: each window aligned at its own first frame (hides drift)
