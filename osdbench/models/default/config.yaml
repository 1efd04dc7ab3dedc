name: shipped/osdcap_i05
seed: 0
seeds:
- 0
eval_dataset: null
eval_from_frame: 1
character:
  inertia: authors
device: cpu
plausibility:
  root_radius: 100.0
  max_angle: 12.57
  quat_norm_min: 0.5
  quat_norm_max: 1.5
compile: false
runs_dir: runs
reports_dir: reports
cache_dir: .cache/osdbench
storage: null
n_workers: auto
threads: auto
logger: csv
dataset:
  ik_feet:
    enabled: true
    floor: 100.0
    stance: 10.0
    slide: 10.0
    sole: 10.0
    stance_height: 0.04
    stance_speed: 0.4
    accept_stance_mm: 15.0
    accept_below_mm: 10.0
  name: cmu
  seed: 0
  fps: 25.0
  window: 50
  stride: 50
  align: recording
  test_subjects:
  - '7'
  - '6'
  - '94'
  - '127'
  val_subjects:
  - '131'
  - '8'
  - '3'
  - '143'
  evaluate_on: test
  test_clips: null
  train_draws: 4
  draw_schedule: all
  eval_draws: 1
  calibration_every: 1
  ik_iters: 400
  max_residual_mm: 30.0
  max_below_floor_mm: 30.0
  max_airborne_s: 1.0
filter:
  name: kalmannet
  init_diag: 0.5
  init_weight_std: 0.001
  dropout: 0.9
dynamics:
  name: pd_mass_scaled
  inertia_bias: true
  control:
    joint_control: torque
    torque_scaling: mass_matrix
    force_clamp:
    - 100000.0
    - 100000.0
    - 100000.0
    damping: relative
  gains:
    kp_ceiling:
    - 900.0
    - 900.0
    - 900.0
    kd_ceiling:
    - 60.0
    - 60.0
    - 60.0
    temperature: 1.0
    learnable: true
  contacts:
    jacobian: com
    grf_compensation: 0.15
    no_slip: false
    ground: none
    ground_point: lowest
    support: authors
    support_floor: 0.1
  integration:
    substeps: 2
    substep_error: reevaluate
    quat_mode: linear
    velocity_limit: 50.0
  priors:
    mass_regularization: 0.0001
    bias_velocity_scale: 0.1
    threads: 1
model:
  name: osdnet
  hidden: 128
  gru_size: 64
  n_layers: 3
  feed_mass_matrix: false
  state_input: authors
  inertia_bias_scale: 0.01
  learn_bone_lengths: true
  skeleton: subject
  complementary_alpha: 0.9
  complementary_learnable: true
  observation_noise: 0.005
  gain_input: authors
  gain_reads_sizes: false
  gain_reads_gap: false
  feet_frame: world
  feet_unit: null
  contact_prior: none
  contact_prior_rule:
  - 0.1
  - 0.02
  - 0.01
  - 0.005
  contact_prior_feet: loop
  innovation: geodesic
  learn_observation_matrices: false
  after_gap: continue
  reference_after_gap: target
  root_position: observed
  root_scale: none
  root_scale_power: 1.0
  initial_state: observation
  initial_velocity: zero
  reset:
    rule: authors
    threshold: 1.6
trainer:
  max_epochs: 8
  batch_size: 32
  lr: 0.0005
  optimizer: adamax
  weight_decay: null
  warmup_epochs: 2
  warmup_lr: null
  milestones:
  - 6
  gamma: 0.1
  grad_clip: 0.8
  num_workers: 0
  limit_train_batches: 1.0
  validate: false
  precision: 32
  deterministic: true
  log_every_n_steps: 10
  loss:
    form: authors
    authors_weights:
    - 0.5
    - 5.0
    - 0.5
    - 5.0
    - 0.5
    - 1.0
    authors_scale: 1.6
    tracking_t_term: state
    sequence_weight: none
    sequence_weight_floor: 0.05
    quamo_weights:
    - 0.1
    - 1.0
    - 0.1
    - 1.0
    w_p_filtered: 0.5
    w_q_filtered: 0.1
    w_p_predicted: 0.7
    w_q_predicted: 0.2
    w_contact: 0.4
    w_acc: 0.14
    w_vel: 0.03
    w_friction: 0.28
    acc_per_frame: true
observation:
  name: randomized
  camera_distance:
  - 3.5
  - 6.0
  camera_height:
  - 0.8
  - 1.8
  jitter: 0.00897
  root_jitter: 0.00127
  depth_drift: 0.06817
  depth_drift_timescale: 1.5
  lateral_drift: 0.04224
  pose_bias: 0.01246
  pose_bias_timescale: 2.0
  burst_rate: 0.71103
  burst_frames: 10
  burst_magnitude: 0.10933
  float_height: 0.01833
  root_rot_noise: 0.01084
  root_flip_rate: 0.01675
  root_flip_frames: 6
  definition_offset: 0.01661
  definition_seed: 7
  mean_pose_shrinkage: 0.05628
  motion_lag: 0.03512
  depth_scale_gain: 1.0
  depth_jitter: 0.00084
  occluded_limb_share: 0.7
  ground_snap: 0.03237
  ground_snap_timescale: 0.3
  depth_pose_error: 0.21157
  foot_snap: 0.68229
  dropout_rate: 0.0
  dropout_burst: 5
  randomize:
    intensity:
    - 0.03
    - 0.5
    per_key:
    - 0.5
    - 2.0
    definition_seed: true
    keys:
    - jitter
    - root_jitter
    - depth_drift
    - lateral_drift
    - pose_bias
    - burst_rate
    - burst_magnitude
    - float_height
    - root_rot_noise
    - root_flip_rate
    - definition_offset
    - mean_pose_shrinkage
    - motion_lag
    - depth_jitter
    - ground_snap
    - depth_pose_error
    - foot_snap
profile_name: default
