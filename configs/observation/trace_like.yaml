# TRACE-like observation model for datasets without a real video estimator (see osdbench/data/observation.py).
# Defaults calibrated on the default benchmark's training subjects (`osdbench data calibrate dataset=cmu --trials 150
# --learned-trials 4`) against the paper's TRACE rows of Tables 1 and 5 and cKF 1/1 of Table 4
# (reports/calibration_cmu.md says how each value was chosen; reports/calibration_synthetic.md, the earlier fit on
# the synthetic motion, is what these were before the benchmark moved to real motion).
name: trace_like
camera_distance: [3.5, 6.0]     # m, camera on a circle around the start position, looking at the subject
camera_height: [0.8, 1.8]       # m
jitter: 0.00897                 # rad, per-joint white noise on joint angles
root_jitter: 0.00127            # m, white noise on the root position
depth_drift: 0.06817            # m, std of the slowly drifting error along the optical axis
depth_drift_timescale: 1.5      # s
lateral_drift: 0.04224          # m, std of the drift perpendicular to the optical axis
pose_bias: 0.01246              # rad, slowly varying per-joint angle bias (the random part of the pose error)
pose_bias_timescale: 2.0        # s
burst_rate: 0.71103             # bursts (self-occlusion) per second
burst_frames: 10
burst_magnitude: 0.10933        # rad, correlated joint error inside a burst
float_height: 0.01833           # m, mean floating offset above the ground
root_rot_noise: 0.01084         # rad
root_flip_rate: 0.01675         # root-rotation failures per second
root_flip_frames: 6
# systematic part (the same rule for every sequence: learnable from training data; osdbench/data/observation.py)
definition_offset: 0.01661       # rad, RMS of a fixed per-joint angle offset (another skeleton's joint definitions)
definition_seed: 7              # which fixed offset: one estimator, one offset
mean_pose_shrinkage: 0.05628    # fraction of each angle's deviation from the mean pose lost (regression to the mean)
motion_lag: 0.03512             # s, causal first-order lag on the joint angles (damped motion)
depth_scale_gain: 1.0           # subject of bone scale s placed at distance d / s**gain (monocular scale ambiguity)
depth_jitter: 0.00084           # m, white depth noise along the optical axis
occluded_limb_share: 0.7        # share of occlusion bursts on the limb turned away from the camera
ground_snap: 0.03237            # share of the lowest foot point's height error removed (feet near the ground)
ground_snap_timescale: 0.3      # s, smoothing of that correction
depth_pose_error: 0.21157       # rad, slowly varying bone swing toward/away from the camera (keeps the 2D image)
foot_snap: 0.68229              # share of each grounded foot's height error removed by its leg's angles
# missing frames (0 by default; the dropout ablation sweeps them)
dropout_rate: 0.0               # fraction of frames without an observation (held last value, valid = 0)
dropout_burst: 5                # frames at 25 Hz, mean length of a gap
# domain randomisation: null here (one estimator); observation=randomized draws each sequence's own
randomize: null
