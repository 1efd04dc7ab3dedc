# Beyond the paper: missing observations. The observation model drops `observation.dropout_rate` of the frames
# in bursts of `observation.dropout_burst` frames (the observation holds its last value there, valid = 0);
# the loop predicts without a Kalman update at those frames. Trained rows train on data with the same rate.
# `M-scaled PD`: dynamics=pd_mass_scaled (the loop that tracks on its own, issue 28): what a prediction that
# does not fall is worth across a gap.
name: dropout
title: "Missing observations: dropout rate 0-50 %"
metrics: [mpjpe, mpjpe_g, grp, accel, gd, skating]
curve: {x_label: "missing frames [fraction]", metrics: [mpjpe, mpjpe_g, accel, skating]}
rows:
  - {name: "TRACE (held) 0%", group: TRACE (held), x: 0.0, overrides: [filter=none, dynamics=none]}
  - {name: "TRACE (held) 10%", group: TRACE (held), x: 0.1, overrides: [filter=none, dynamics=none, observation.dropout_rate=0.1]}
  - {name: "TRACE (held) 25%", group: TRACE (held), x: 0.25, overrides: [filter=none, dynamics=none, observation.dropout_rate=0.25]}
  - {name: "TRACE (held) 50%", group: TRACE (held), x: 0.5, overrides: [filter=none, dynamics=none, observation.dropout_rate=0.5]}
  - {name: "cKF_1/1 0%", group: cKF_1/1, x: 0.0, overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias]}
  - {name: "cKF_1/1 10%", group: cKF_1/1, x: 0.1, overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias, observation.dropout_rate=0.1]}
  - {name: "cKF_1/1 25%", group: cKF_1/1, x: 0.25, overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias, observation.dropout_rate=0.25]}
  - {name: "cKF_1/1 50%", group: cKF_1/1, x: 0.5, overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias, observation.dropout_rate=0.5]}
  - {name: "OSDCap 0%", group: OSDCap, x: 0.0, overrides: [filter=kalmannet, dynamics=pd_inertia_bias]}
  - {name: "OSDCap 10%", group: OSDCap, x: 0.1, overrides: [filter=kalmannet, dynamics=pd_inertia_bias, observation.dropout_rate=0.1]}
  - {name: "OSDCap 25%", group: OSDCap, x: 0.25, overrides: [filter=kalmannet, dynamics=pd_inertia_bias, observation.dropout_rate=0.25]}
  - {name: "OSDCap 50%", group: OSDCap, x: 0.5, overrides: [filter=kalmannet, dynamics=pd_inertia_bias, observation.dropout_rate=0.5]}
  - {name: "cKF_1/1, M-scaled PD 0%", group: "cKF_1/1, M-scaled PD", x: 0.0, overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_mass_scaled]}
  - {name: "cKF_1/1, M-scaled PD 10%", group: "cKF_1/1, M-scaled PD", x: 0.1, overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_mass_scaled, observation.dropout_rate=0.1]}
  - {name: "cKF_1/1, M-scaled PD 25%", group: "cKF_1/1, M-scaled PD", x: 0.25, overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_mass_scaled, observation.dropout_rate=0.25]}
  - {name: "cKF_1/1, M-scaled PD 50%", group: "cKF_1/1, M-scaled PD", x: 0.5, overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_mass_scaled, observation.dropout_rate=0.5]}
  - {name: "OSDCap, M-scaled PD 0%", group: "OSDCap, M-scaled PD", x: 0.0, overrides: [filter=kalmannet, dynamics=pd_mass_scaled]}
  - {name: "OSDCap, M-scaled PD 10%", group: "OSDCap, M-scaled PD", x: 0.1, overrides: [filter=kalmannet, dynamics=pd_mass_scaled, observation.dropout_rate=0.1]}
  - {name: "OSDCap, M-scaled PD 25%", group: "OSDCap, M-scaled PD", x: 0.25, overrides: [filter=kalmannet, dynamics=pd_mass_scaled, observation.dropout_rate=0.25]}
  - {name: "OSDCap, M-scaled PD 50%", group: "OSDCap, M-scaled PD", x: 0.5, overrides: [filter=kalmannet, dynamics=pd_mass_scaled, observation.dropout_rate=0.5]}
