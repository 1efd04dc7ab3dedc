# Domain randomisation over the TRACE-like model (osdbench/data/observation.py, `randomized`): each sequence
# is observed by an estimator of its own, so a row trained on it learns to correct noise, not one estimator's
# bias. It trains the shipped default model (docs/models.md); trace_like's calibrated values are the centre.
defaults:
  - trace_like
  - _self_

name: randomized
randomize:
  intensity: [0.1, 2.5]       # log-uniform per-sequence factor on every key below (near-clean to 2.5x TRACE)
  per_key: [0.5, 2.0]         # log-uniform factor of each key, drawn per sequence (shares clipped to 1)
  definition_seed: true       # a fixed per-joint offset of its own per sequence (systematic part randomised)
  keys: [jitter, root_jitter, depth_drift, lateral_drift, pose_bias, burst_rate, burst_magnitude, float_height,
         root_rot_noise, root_flip_rate, definition_offset, mean_pose_shrinkage, motion_lag, depth_jitter,
         ground_snap, depth_pose_error, foot_snap]
