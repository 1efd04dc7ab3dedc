# Issue 28: what lets the physics carry the motion, measured on the validation subjects of the real-motion
# benchmark (dataset=cmu, dataset.evaluate_on=val; never the test split), each clip under 5 observation draws
# (dataset.eval_draws=5: one draw of the 20 validation windows cannot choose on global error, docs/results.md).
# One row per named config value that the diagnosis (reports/physics_diagnosis.md) points at, the defaults
# first. `predicted` Jacobians: the head's bias starts at the rest pose's exact Jacobians (ours before issue 28; the authors fix the
# root-translation rows to the identity and start the rest near zero, the default `authors`).
# `prescribed`: the joints follow the PD acceleration, the root the floating-base rows of eq. 1, with gains
# as accelerations per unit error (kp 900, kd 60: critically damped at 30 rad/s).
# `relative damping`: the PD damps the velocity toward the target's own (-kd (qd - qd_target)) instead of toward
# zero; `no slip`: the feet in contact do not slide (the root's horizontal velocity corrected after each frame);
# `fresh draw per epoch`: each epoch trains on a new draw of the observation noise (reports/root_diagnosis.md).
# `COM support`: the ground's support acts through the centre of mass's Jacobian instead of at the pelvis
# (dynamics.contacts.jacobian=com). `M-scaled PD`: the PD force is M(q) a (joint_control=torque,
# torque_scaling=mass_matrix), every mode of the loop at omega^2 = kp (kp 900, kd 60: critically damped at
# 30 rad/s), the group clamps out of the way (they would clamp M a entrywise); reports/physics_diagnosis_cmu.md.
# The cKF rows: a constant gain, so what the physics' prediction is worth to the fusion (1/100 trusts it most).
name: physics
title: "Physics that carries the motion (validation subjects, 5 observation draws)"
metrics: [mpjpe, mpjpe_g, mpjpe_pa, pck, grp, accel, gd, skating]
rows:
  - name: TRACE
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=none]
  - name: "PD (only)"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd_inertia_bias]
  - name: "PD (only) | no inertia bias"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd]
  - name: "PD (only) | predicted Jacobians"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=predicted]
  - name: "PD (only) | Pinocchio Jacobians"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=pinocchio]
  - name: "PD (only) | predicted Jacobians, prescribed joints"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=predicted, dynamics.control.joint_control=prescribed,
                "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]"]
  - name: "PD (only) | relative damping"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd_inertia_bias,
                dynamics.control.damping=relative]
  - name: "PD (only) | no slip"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd_inertia_bias,
                dynamics.contacts.no_slip=true]
  - name: "PD (only) | COM support"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=com]
  - name: "PD (only) | M-scaled PD, COM support"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=com, dynamics.control.joint_control=torque,
                dynamics.control.torque_scaling=mass_matrix, "dynamics.control.force_clamp=[1e5,1e5,1e5]",
                "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]"]
  - name: "OSDCap"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias]
  - name: "OSDCap | relative damping"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias,
                dynamics.control.damping=relative]
  - name: "OSDCap | no slip"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias,
                dynamics.contacts.no_slip=true]
  - name: "OSDCap | fresh draw per epoch"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias,
                dataset.train_draws=4, dataset.draw_schedule=per_epoch]
  - name: "OSDCap | predicted Jacobians"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=predicted]
  - name: "OSDCap | predicted Jacobians, prescribed joints"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=predicted, dynamics.control.joint_control=prescribed,
                "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]"]
  - name: "OSDCap | COM support"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=com]
  - name: "OSDCap | M-scaled PD, COM support"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=com, dynamics.control.joint_control=torque,
                dynamics.control.torque_scaling=mass_matrix, "dynamics.control.force_clamp=[1e5,1e5,1e5]",
                "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]"]
  - name: "cKF 1/1"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=classical_kf, filter.ratio=1,
                dynamics=pd_inertia_bias]
  - name: "cKF 1/100"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=classical_kf, filter.ratio=0.01,
                dynamics=pd_inertia_bias]
  - name: "cKF 1/1 | M-scaled PD, COM support"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=classical_kf, filter.ratio=1,
                dynamics=pd_inertia_bias, dynamics.contacts.jacobian=com, dynamics.control.joint_control=torque,
                dynamics.control.torque_scaling=mass_matrix, "dynamics.control.force_clamp=[1e5,1e5,1e5]",
                "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]"]
  - name: "cKF 1/100 | M-scaled PD, COM support"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=classical_kf, filter.ratio=0.01,
                dynamics=pd_inertia_bias, dynamics.contacts.jacobian=com, dynamics.control.joint_control=torque,
                dynamics.control.torque_scaling=mass_matrix, "dynamics.control.force_clamp=[1e5,1e5,1e5]",
                "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]"]
