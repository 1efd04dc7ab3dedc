# Issue 28, item 3: cKF 1/100, the constant gain that trusts the physics' prediction most (Q/R = 1/100), on the
# test subjects. Under the authors' law it varies by seed (tools/ckf_stability.py: its gain is too small for
# the prediction's error growth). `M-scaled PD`: the loop whose PD tracks on its own (dynamics=pd_mass_scaled);
# `relative damping`: the PD also damps toward its target's velocity (dynamics.control.damping=relative), so
# that the prediction carries the motion (reports/velocity_carry.md, where these rows were chosen on the
# validation subjects). The cKF rows of Table 4 are configs/ablation/ckf_ratios.yaml (the README's main job).
name: ckf_prediction
title: "cKF 1/100 with a prediction that tracks (test subjects)"
metrics: [mpjpe, mpjpe_g, mpjpe_pa, pck, grp, accel]
rows:
  - name: TRACE
    overrides: [filter=none, dynamics=none]
    paper: {mpjpe: 78.4, mpjpe_g: 153.9, mpjpe_pa: 62.7, pck: 88.1, grp: 128.2, accel: 19.7}
  - name: cKF_1/1
    overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias]
    paper: {mpjpe: 59.9, mpjpe_g: 117.6, mpjpe_pa: 43.2, pck: 94.8, grp: 100.1, accel: 6.5}
  - name: cKF_1/100
    overrides: [filter=classical_kf, filter.ratio=0.01, dynamics=pd_inertia_bias]
    paper: {mpjpe: 65.3, mpjpe_g: 132.3, mpjpe_pa: 44.0, pck: 93.5, grp: 110.2, accel: 9.7}
  - name: "cKF_1/100, M-scaled PD (ours)"
    overrides: [filter=classical_kf, filter.ratio=0.01, dynamics=pd_mass_scaled]
  - name: "cKF_1/100, M-scaled PD, relative damping (ours)"
    overrides: [filter=classical_kf, filter.ratio=0.01, dynamics=pd_mass_scaled, dynamics.control.damping=relative]
