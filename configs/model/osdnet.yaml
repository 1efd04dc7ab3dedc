# OSDNet: trunk of 3 FC layers (LayerNorm + LeakyReLU) and heads (PD gains, inertia bias, contacts,
# foot forces, Jacobian). Sizes are set by the profile. Defaults: the authors' (common/networks.py, main.py).
name: osdnet
hidden: 256
gru_size: 128                 # KalmanNet GRU size (appendix A)
n_layers: 3
feed_mass_matrix: true        # feed flattened M(q) (66^2 values) into the trunk (authors' code)
state_input: authors          # authors: [keypoints, q, qd, obs, pose error, contacts, COM] (349) | compact:
                              # [q, qd, obs - q] (200); osdbench/core/features.py
inertia_bias_scale: 0.01
learn_bone_lengths: true      # bone lengths trained (init: the Human3.6M average), frozen at test (paper, authors)
complementary_alpha: 0.9      # low-pass (1 - a) prev + a obs on the observed joint angles (authors); null = off
complementary_learnable: true
observation_noise: 5.0e-3     # Gaussian noise on the observation in training (authors); 0 = off
