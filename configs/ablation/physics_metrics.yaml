# Table 5 of the paper: physics-based metrics of the kinematics input and OSDCap.
name: physics_metrics
title: "Table 5: physics-based metrics"
metrics: [gp, gd, friction, velocity, skating, foot_float]
rows:
  - name: TRACE
    overrides: [filter=none, dynamics=none]
    paper: {gp: 2.6, gd: 12.5, friction: 31.5, velocity: 22.4, skating: 37.0}
  - name: OSDCap
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias]
    paper: {gp: 5.3, gd: 8.2, friction: 14.6, velocity: 12.8, skating: 15.2}
