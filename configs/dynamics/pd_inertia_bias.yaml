# As pd, plus the learned symmetric inertia bias M^b added to M^-1 (eq. 9).
defaults:
  - pd
  - _self_
name: pd_inertia_bias
inertia_bias: true
