# Beyond the paper: every kinematic filter alone on the observation, every fusion filter with the physics
# (pd_inertia_bias), on Table 3's metrics plus GD and foot skating, with online/offline and per-frame cost.
name: filter_zoo
title: "Filter zoo: kinematic filters alone, fusion filters with the physics"
metrics: [mpjpe, mpjpe_g, mpjpe_pa, pck, grp, accel, gd, skating]
cost_column: true
rows:
  - name: TRACE
    overrides: [filter=none, dynamics=none]
    paper: {mpjpe: 78.4, mpjpe_g: 153.9, mpjpe_pa: 62.7, pck: 88.1, grp: 128.2, accel: 19.7, gd: 12.5, skating: 37.0}
  - name: median
    overrides: [filter=median, dynamics=none]
    paper: {mpjpe: 78.2, mpjpe_g: 153.1, mpjpe_pa: 62.6, pck: 88.2, grp: 127.4, accel: 13.6}
  - name: Gaussian
    overrides: [filter=gaussian, dynamics=none]
    paper: {mpjpe: 77.8, mpjpe_g: 162.4, mpjpe_pa: 62.4, pck: 88.5, grp: 126.7, accel: 6.5}
  - name: Savitzky-Golay
    overrides: [filter=savgol, dynamics=none]
  - name: RTS smoother
    overrides: [filter=rts, dynamics=none]
  - name: One-Euro
    overrides: [filter=one_euro, dynamics=none]
  - name: cKF_kin_only
    overrides: [filter=kin_only_kf, dynamics=none]
    paper: {mpjpe: 78.3, mpjpe_g: 153.0, mpjpe_pa: 63.0, pck: 87.9, grp: 127.4, accel: 7.8}
  - name: PD (only)
    overrides: [filter=none, dynamics=pd_inertia_bias]
    paper: {mpjpe: 87.7, mpjpe_g: 145.0, mpjpe_pa: 67.7, pck: 82.7, grp: 105.9, accel: 6.4}
  - name: cKF_1/1
    overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias]
    paper: {mpjpe: 59.9, mpjpe_g: 117.6, mpjpe_pa: 43.2, pck: 94.8, grp: 100.1, accel: 6.5}
  - name: OSDCap
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias]
    paper: {mpjpe: 54.0, mpjpe_g: 111.0, mpjpe_pa: 40.0, pck: 95.9, grp: 94.8, accel: 8.7, gd: 8.2, skating: 15.2}
