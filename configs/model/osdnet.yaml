# OSDNet (trunk of 3 FC layers with LayerNorm + LeakyReLU; heads for PD gains, inertia bias, contacts, foot
# forces, Jacobian) and the closed loop's own choices (osdbench/method/). Sizes are set by the profile.
# Defaults: the authors' (common/networks.py, main.py).
name: osdnet
hidden: 256
gru_size: 128                 # KalmanNet GRU size (appendix A)
n_layers: 3
heads: authors                # authors: their heads (common/networks.py; osdbench/method/authors_net.py): two layers
                              # each, one LayerNorm shared by the trunk, contact and force heads on their 73 values |
                              # ours: one-layer heads on the trunk and the feet's 36 values (before issue 53)
head_width: 128               # authors: each head's hidden width (their out_dim)
feed_mass_matrix: true        # feed flattened M(q) (66^2 values) into the trunk (authors' code)
state_input: authors          # authors: [keypoints, q, qd, obs, pose error, contacts, COM] (349) | compact:
                              # [q, qd, obs - q] (200); osdbench/core/features.py
inertia_bias_scale: 0.01
learn_bone_lengths: true      # bone lengths trained (init: the Human3.6M average), frozen at test (paper, authors)
skeleton: subject             # subject: each sequence's own bones (the retargeting's / IK fit's bone_log_scale, the
                              # synthetic subject's scale) scale the proxy's in the loop, the loss and the metrics |
                              # average: the same average bones for every sequence (docs/decisions.md)
complementary_alpha: 0.9      # low-pass (1 - a) prev + a obs on the observed joint angles (authors); null = off
complementary_learnable: true
contact_temperature: 0.1      # contact probabilities sigmoid(logit / T) (authors: c_temp 0.1)
observation_noise: 5.0e-3     # Gaussian noise on the observation in training (authors); 0 = off
# the loop (osdbench/method/loop_rules.py, osdbench/core/features.py)
gain_input: authors           # authors: the gain network reads [state vector, (M), last obs. diff & innovation,
                              # evolution, update] | compact: [q, qd, evolution, update, innovation, obs. diff]
gain_reads_sizes: false       # true: the gain input also holds log |d| of its two observation differences (a noise
                              # level is a size; osdbench/core/features.py)
gain_reads_gap: false         # true: the gain input also holds log(1 + n), n the frames predicted since the last
                              # observation (a Kalman gain grows over a gap: the covariance does)
feet_frame: world             # what the contact and force heads read of the 6 foot points: world positions (ours so
                              # far) | root: horizontal positions relative to the root's, heights kept (a contact looks
                              # the same anywhere in the room); their velocities either way
feet_unit: null               # null: those positions in m, velocities in m/s (ours so far) | a length (m): positions
                              # and per-frame displacements in units of it (0.02: a foot 4 cm up reads 2; a head
                              # moved ~lr a step cannot turn hundredths into a contact decision in a CPU budget)
contact_prior: none           # none: the contact probabilities are the head's alone | paper_rule: the head's logit
                              # plus the paper's contact rule (appendix D) on the loop's own feet, informed from
                              # step 0 (after 80 steps the head alone is at chance: reports/contact_diagnosis.md)
contact_prior_rule: [0.10, 0.02, 0.01, 0.005]  # paper_rule: the foot keypoint within 0.10 m of the ground and moved
                              # < 0.02 m a frame (the labels' rule), each margin over its softness (m, m / frame)
contact_prior_feet: loop      # paper_rule: whose feet the rule reads: loop (the loop's own, q_t) | observation (the
                              # newest observation's: a loop whose estimate floats cannot talk itself out of contact)
innovation: product           # product: the authors' quaternion-product innovation and update (K = I turns the root
                              # 1/3 of the way) | linear: raw 67-vector | geodesic: rotation vector, K = I gives the obs.
learn_observation_matrices: true  # C, H of eq. 3 trained (authors) | false: held at I (a learned C undoes the training
                              # estimator's systematic error, in inputs that may not have it)
after_gap: continue           # observations back after missing frames: continue from the state predicted through the
                              # gap | restart: the loop starts again from the observation (as at a sequence's start)
reference_after_gap: target   # with dynamics.control.damping relative*: the damping's reference velocity on the first
                              # observed frame after a gap: target: the filtered state's (the correction included) |
                              # prediction: the prediction's own (ours; the gap's correction moves the state only)
root_position: filtered      # filtered: the root's position updated by the gain like every coordinate (authors) |
                              # observed: set to the observation's on observed frames (ours: the prediction lags a
                              # moving root and knows nothing of its place the observation lacks; docs/models.md)
root_scale: none              # none: the observation's root as given (authors) | subject: its horizontal path times
                              # s ** root_scale_power, s the subject's body size from its bones (a monocular estimator
                              # that assumes an average body draws a subject of size s a path 1 / s long; ours, it
                              # reads the subject's true size: docs/decisions.md)
root_scale_power: 1.0         # root_scale: subject: 1 is the pinhole camera's relation
initial_state: observation    # observation: the loop starts at the first observation (ours) | learned: at
                              # normalise(W (obs_0 + [b, 0])), W (67 x 67) from I and the root offset b trained
                              # (the authors' main.py; osdbench/method/loop_rules.py, LoopStart)
initial_velocity: zero        # zero: at rest (ours) | observed: (obs_1 - obs_0) / dt on the state's tangent |
                              # learned: A (authors' pose error of obs_1 vs obs_0) + c, A and c trained (authors)
reset:                        # root-rotation failures of the observation
  rule: authors               # authors: |yaw of the root innovation vs q_t| > threshold -> the observation's
                              # rotation and joints replaced by the prediction, qd zeroed | ours: rotation angle
                              # vs the prediction, root rotation replaced, root spin zeroed
  threshold: 1.6              # rad
