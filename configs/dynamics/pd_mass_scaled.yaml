# As pd_inertia_bias, with the two changes that let the PD loop track on its own (issue 28,
# reports/physics_diagnosis_cmu.md): the ground carries the body at its centre of mass, and the PD force is
# M(q) (kp e - kd qd), every mode of the loop at omega^2 = kp (kp 900, kd 60: critically damped at 30 rad/s).
# Not the authors' law. The rows of configs/ablation/{physics,optimal_state}.yaml spell these values out as
# overrides of pd_inertia_bias (tests/test_dynamics_parts.py keeps the two the same).
defaults:
  - pd_inertia_bias
  - _self_
name: pd_mass_scaled
control:
  joint_control: torque
  torque_scaling: mass_matrix
  force_clamp: [1.0e5, 1.0e5, 1.0e5]   # the group clamps would clamp M a entrywise and break the decoupling
gains:
  kp_ceiling: [900.0, 900.0, 900.0]
  kd_ceiling: [60.0, 60.0, 60.0]
contacts:
  jacobian: com
