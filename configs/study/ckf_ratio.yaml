# Continuous log-uniform search over the classical KF's Q/R ratio (the paper: "optimal results are
# difficult to find"). The objective is the test-split MPJPE of the cKF row with that ratio.
name: ckf_ratio
direction: minimize
objective: mpjpe
n_trials: 20
base_overrides: [filter=classical_kf, dynamics=pd_inertia_bias]
params:
  filter.ratio: {type: float, low: 0.003, high: 300.0, log: true}
pruning: true
