# OSDNet training hyper-parameters: learning rate, loss weights, PD-gain ceilings.
name: osdnet
direction: minimize
objective: mpjpe
n_trials: 20
base_overrides: [filter=kalmannet, dynamics=pd_inertia_bias]
params:
  trainer.lr: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  trainer.loss.w_p_filtered: {type: float, low: 0.1, high: 2.0, log: true}
  trainer.loss.w_p_predicted: {type: float, low: 0.1, high: 2.0, log: true}
  trainer.loss.w_acc: {type: float, low: 0.01, high: 1.0, log: true}
  dynamics.gains.kp_ceiling: {type: float_list, low: 100.0, high: 3000.0, log: true, size: 3}
pruning: true
