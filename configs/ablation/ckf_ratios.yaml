# Table 4 of the paper: classical Kalman filter with fixed process/measurement noise ratios Q/R.
name: ckf_ratios
title: "Table 4: classical Kalman filter (Q/R ratios)"
metrics: [mpjpe, mpjpe_g, mpjpe_pa, pck, grp, accel]
rows:
  - name: TRACE
    overrides: [filter=none, dynamics=none]
    paper: {mpjpe: 78.4, mpjpe_g: 153.9, mpjpe_pa: 62.7, pck: 88.1, grp: 128.2, accel: 19.7}
  - name: cKF_kin_only
    overrides: [filter=kin_only_kf, dynamics=none]
    paper: {mpjpe: 78.3, mpjpe_g: 153.0, mpjpe_pa: 63.0, pck: 87.9, grp: 127.4, accel: 7.8}
  - name: cKF_100/1
    overrides: [filter=classical_kf, filter.ratio=100, dynamics=pd_inertia_bias]
    paper: {mpjpe: 60.9, mpjpe_g: 120.7, mpjpe_pa: 43.4, pck: 94.3, grp: 102.0, accel: 7.7}
  - name: cKF_10/1
    overrides: [filter=classical_kf, filter.ratio=10, dynamics=pd_inertia_bias]
    paper: {mpjpe: 61.5, mpjpe_g: 122.6, mpjpe_pa: 43.7, pck: 94.4, grp: 103.0, accel: 9.1}
  - name: cKF_1/1
    overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias]
    paper: {mpjpe: 59.9, mpjpe_g: 117.6, mpjpe_pa: 43.2, pck: 94.8, grp: 100.1, accel: 6.5}
  - name: cKF_1/10
    overrides: [filter=classical_kf, filter.ratio=0.1, dynamics=pd_inertia_bias]
    paper: {mpjpe: 63.6, mpjpe_g: 124.0, mpjpe_pa: 44.3, pck: 93.8, grp: 102.7, accel: 11.5}
  - name: cKF_1/100
    overrides: [filter=classical_kf, filter.ratio=0.01, dynamics=pd_inertia_bias]
    paper: {mpjpe: 65.3, mpjpe_g: 132.3, mpjpe_pa: 44.0, pck: 93.5, grp: 110.2, accel: 9.7}
  - name: OSDCap
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias]
    paper: {n_params: 7.2e6, mpjpe: 54.0, mpjpe_g: 111.0, mpjpe_pa: 40.0, pck: 95.9, grp: 94.8, accel: 8.7}
