# Transfer between the synthetic benchmark and real CMU motion: each method trained on one and tested on both
# (the real test split: dataset=cmu's test subjects). A row trained on a dataset is trained once and its
# weights serve both of its test sets (the run store keys weights by the training config).
# In-domain rows come first so that two workers never train the same weights at once; the cross rows
# reuse them. The TRACE rows are the observation each test set gives (its "input" column).
name: transfer
title: "Transfer: trained on synthetic or real motion, tested on both"
metrics: [mpjpe, mpjpe_g, grp, accel, gd, skating]
rows:
  - name: "TRACE | test synthetic"
    overrides: [dataset=synthetic, filter=none, dynamics=none]
  - name: "TRACE | test real"
    overrides: [dataset=cmu, filter=none, dynamics=none]
  - name: "OSDCap | synthetic -> synthetic"
    overrides: [dataset=synthetic, filter=kalmannet, dynamics=pd_inertia_bias]
  - name: "OSDCap | real -> real"
    overrides: [dataset=cmu, filter=kalmannet, dynamics=pd_inertia_bias]
  - name: "cKF_1/1 | synthetic -> synthetic"
    overrides: [dataset=synthetic, filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias]
  - name: "cKF_1/1 | real -> real"
    overrides: [dataset=cmu, filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias]
  - name: "PD (only) | synthetic -> synthetic"
    overrides: [dataset=synthetic, filter=none, dynamics=pd_inertia_bias]
  - name: "PD (only) | real -> real"
    overrides: [dataset=cmu, filter=none, dynamics=pd_inertia_bias]
  - name: "OSDCap | synthetic -> real"
    overrides: [dataset=synthetic, eval_dataset=cmu, filter=kalmannet, dynamics=pd_inertia_bias]
  - name: "OSDCap | real -> synthetic"
    overrides: [dataset=cmu, eval_dataset=synthetic, filter=kalmannet, dynamics=pd_inertia_bias]
  - name: "cKF_1/1 | synthetic -> real"
    overrides: [dataset=synthetic, eval_dataset=cmu, filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias]
  - name: "cKF_1/1 | real -> synthetic"
    overrides: [dataset=cmu, eval_dataset=synthetic, filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias]
  - name: "PD (only) | synthetic -> real"
    overrides: [dataset=synthetic, eval_dataset=cmu, filter=none, dynamics=pd_inertia_bias]
  - name: "PD (only) | real -> synthetic"
    overrides: [dataset=cmu, eval_dataset=synthetic, filter=none, dynamics=pd_inertia_bias]
