# TRACE-like observation model for datasets without a real video estimator (see osdbench/data/observation.py).
# Defaults calibrated with `osdbench data calibrate` against the paper's TRACE row (reports/calibration.md).
name: trace_like
camera_distance: [3.5, 6.0]     # m, camera on a circle around the start position, looking at the subject
camera_height: [0.8, 1.8]       # m
jitter: 0.00913                 # rad, per-joint white noise on joint angles
root_jitter: 0.00054            # m, white noise on the root position
depth_drift: 0.24758            # m, std of the slowly drifting error along the optical axis
depth_drift_timescale: 1.5      # s
lateral_drift: 0.03082          # m, std of the drift perpendicular to the optical axis
pose_bias: 0.097                # rad, slowly varying per-joint angle bias (systematic pose error)
pose_bias_timescale: 2.0        # s
burst_rate: 0.7037              # bursts (self-occlusion) per second
burst_frames: 10
burst_magnitude: 0.1403         # rad, correlated joint error inside a burst
float_height: 0.06737           # m, mean floating offset above the ground
root_rot_noise: 0.01577         # rad
root_flip_rate: 0.00966         # root-rotation failures per second
root_flip_frames: 6
