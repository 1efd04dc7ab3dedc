# Meta-PD controller (eq. 7) + forward dynamics (eq. 1) with M^-1 from Pinocchio; contact forces (eq. 8).
name: pd
inertia_bias: false
substeps: 2                    # velocity update in sub-steps of dt/substeps (authors' code: 2 half-steps)
quat_mode: exp                 # root rotation integration: exp | linear (appendix E)
# PD gains = ceiling * sigmoid(x / T), per group translation / rotation / joints. With
# torque_scaling=mass_matrix they are accelerations per unit error (1/s^2, 1/s): 900 = 1/dt^2 at 30 Hz.
# The paper's [30, 14, 1.9] / [1.5, 0.1, 0.05] belong to torque_scaling=total_mass (authors' code).
kp_ceiling: [900.0, 900.0, 900.0]
kd_ceiling: [60.0, 60.0, 60.0]
gain_temperature: 1.0          # gains = ceiling * sigmoid(x / T)
learn_ceilings: true
force_clamp: [1500.0, 500.0, 100.0]   # per group, on the scaled PD force (authors' code values)
joint_control: prescribed       # prescribed (ours: joints follow the PD, root by floating-base dynamics) | torque
torque_scaling: mass_matrix      # with joint_control=torque: mass_matrix | total_mass (authors code)
velocity_limit: 50.0           # |qd| clamp (m/s, rad/s), a safety net against divergence
contact_jacobian: predicted    # predicted (paper) | pinocchio (exact foot Jacobians)
rotation_reset: 1.6            # rad: larger root-rotation innovation -> use the prediction, reset qd
mass_regularization: 1.0e-4    # added to diag(M) before inversion (Euler chains are singular at gimbal lock)
prior_threads: 1               # threads for the Pinocchio priors
