# Table 3 of the paper: impact of OSDNet's optimal-state estimation (ablation subset of Human3.6M).
name: optimal_state
title: "Table 3: optimal-state estimation"
metrics: [mpjpe, mpjpe_g, mpjpe_pa, pck, grp, accel]
rows:
  - name: TRACE
    overrides: [filter=none, dynamics=none]
    paper: {mpjpe: 78.4, mpjpe_g: 153.9, mpjpe_pa: 62.7, pck: 88.1, grp: 128.2, accel: 19.7}
  - name: TRACE (median)
    overrides: [filter=median, dynamics=none]
    paper: {mpjpe: 78.2, mpjpe_g: 153.1, mpjpe_pa: 62.6, pck: 88.2, grp: 127.4, accel: 13.6}
  - name: TRACE (Gaussian)
    overrides: [filter=gaussian, dynamics=none]
    paper: {mpjpe: 77.8, mpjpe_g: 162.4, mpjpe_pa: 62.4, pck: 88.5, grp: 126.7, accel: 6.5}
  - name: PD (only)
    overrides: [filter=none, dynamics=pd_inertia_bias]
    paper: {n_params: 8.4e6, mpjpe: 87.7, mpjpe_g: 145.0, mpjpe_pa: 67.7, pck: 82.7, grp: 105.9, accel: 6.4}
  - name: PD (Gaussian)
    overrides: [filter=gaussian, dynamics=pd_inertia_bias]
    paper: {n_params: 8.4e6, mpjpe: 77.7, mpjpe_g: 136.0, mpjpe_pa: 61.0, pck: 86.5, grp: 103.2, accel: 5.2}
  - name: "PD (only), M-scaled PD + COM support (ours)"
    overrides: [filter=none, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=com, dynamics.control.joint_control=torque,
                dynamics.control.torque_scaling=mass_matrix, "dynamics.control.force_clamp=[1e5,1e5,1e5]",
                "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]"]
  - name: "PD (Gaussian), M-scaled PD + COM support (ours)"
    overrides: [filter=gaussian, dynamics=pd_inertia_bias,
                dynamics.contacts.jacobian=com, dynamics.control.joint_control=torque,
                dynamics.control.torque_scaling=mass_matrix, "dynamics.control.force_clamp=[1e5,1e5,1e5]",
                "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]"]
  - name: OSDCap (no bias)
    overrides: [filter=kalmannet, dynamics=pd]
    paper: {n_params: 6.6e6, mpjpe: 55.0, mpjpe_g: 111.9, mpjpe_pa: 40.0, pck: 95.7, grp: 94.9, accel: 9.5}
  - name: OSDCap
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias]
    paper: {n_params: 7.2e6, mpjpe: 54.0, mpjpe_g: 111.0, mpjpe_pa: 40.0, pck: 95.9, grp: 94.8, accel: 8.7}
