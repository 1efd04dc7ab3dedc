# Beyond the paper: rejoining the observation after a gap (issue 28). With `model.after_gap: continue` (the
# default) the loop goes on from the state it predicted through a gap; `restart` starts it again from the
# observation that ends the gap, as at a sequence's start (reports/dropout_gaps.md: the M-scaled loop holds
# through a gap as well as the observation and loses on the observed frames after it). Chosen on the validation
# split (docs/results.md); the held rows and the `continue` row as in `dropout`, trained again at this code.
name: dropout_restart
title: "Missing observations: restarting the loop after a gap"
metrics: [mpjpe, mpjpe_g, grp, accel, gd, skating]
curve: {x_label: "missing frames [fraction]", metrics: [mpjpe, mpjpe_g, accel, skating]}
rows:
  - {name: "TRACE (held) 25%", group: TRACE (held), x: 0.25, overrides: [filter=none, dynamics=none, observation.dropout_rate=0.25]}
  - {name: "TRACE (held) 50%", group: TRACE (held), x: 0.5, overrides: [filter=none, dynamics=none, observation.dropout_rate=0.5]}
  - {name: "OSDCap, M-scaled PD 50%", group: "OSDCap, M-scaled PD", x: 0.5, overrides: [filter=kalmannet, dynamics=pd_mass_scaled, observation.dropout_rate=0.5]}
  - {name: "OSDCap, M-scaled PD, restart 25%", group: "OSDCap, M-scaled PD, restart", x: 0.25, overrides: [filter=kalmannet, dynamics=pd_mass_scaled, model.after_gap=restart, observation.dropout_rate=0.25]}
  - {name: "OSDCap, M-scaled PD, restart 50%", group: "OSDCap, M-scaled PD, restart", x: 0.5, overrides: [filter=kalmannet, dynamics=pd_mass_scaled, model.after_gap=restart, observation.dropout_rate=0.5]}
  - {name: "OSDCap, restart 50%", group: "OSDCap, restart", x: 0.5, overrides: [filter=kalmannet, dynamics=pd_inertia_bias, model.after_gap=restart, observation.dropout_rate=0.5]}
