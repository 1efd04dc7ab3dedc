# Meta-PD controller (eq. 7) + forward dynamics (eq. 1) with M^-1 from Pinocchio; contact forces (eq. 8).
name: pd
inertia_bias: false
substeps: 2                    # velocity update in sub-steps of dt/substeps (authors' code: 2 half-steps)
quat_mode: exp                 # root rotation integration: exp | linear (appendix E)
kp_ceiling: [30.0, 14.0, 1.9]  # translation / rotation / joints (paper; authors' code: [25, 12, 1.6])
kd_ceiling: [1.5, 0.1, 0.05]
gain_temperature: 1.0          # gains = ceiling * sigmoid(x / T)
learn_ceilings: true
force_clamp: [1500.0, 500.0, 100.0]   # per group, after multiplying PD torques by the character mass
scale_torque_by_mass: true
contact_jacobian: predicted    # predicted (paper) | pinocchio (exact foot Jacobians)
rotation_reset: 1.6            # rad: larger root-rotation innovation -> use the prediction, reset qd
mass_regularization: 1.0e-4    # added to diag(M) before inversion (Euler chains are singular at gimbal lock)
prior_threads: 1               # threads for the Pinocchio priors
