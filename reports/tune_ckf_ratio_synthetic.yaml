study: tune-ckf_ratio-synthetic-default
objective: mpjpe
best_value: 76.47446288912259
best_params:
  filter.ratio: 3.096978105592969
n_trials: 6
split: validation subject [5]
