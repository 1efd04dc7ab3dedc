# OSDNet: trunk of 3 FC layers (LayerNorm + LeakyReLU) and heads (PD gains, inertia bias, contacts,
# foot forces, Jacobian). Sizes are set by the profile.
name: osdnet
hidden: 256
gru_size: 128                 # KalmanNet GRU size (appendix A)
n_layers: 3
feed_mass_matrix: true        # feed flattened M(q) (66^2 values) into the trunk (authors' code)
inertia_bias_scale: 0.01
learn_bone_lengths: false
complementary_alpha: null     # low-pass alpha on observed joint angles (authors' code ~0.9); null = off
