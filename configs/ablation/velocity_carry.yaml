# Issue 28: does the fusing loop's physics prediction carry the motion? In a fusing row the PD pulls the
# prediction q_{t+1|t} toward the filtered state q_{t+1|t+1}, and the velocity it ends with is the next
# prediction's. At a constant velocity V that velocity settles at a / (1 + a) V with the authors' damping toward
# rest (a = kp dt / kd per unit mass) and at V with damping toward the target's own velocity
# (dynamics.control.damping: relative; tests/test_dynamics_parts.py), reached within a few frames only when the
# PD is fast (the M-scaled law, kp 900 / kd 60: critically damped at 30 rad/s). Measured on the validation
# subjects of the real-motion benchmark (dataset=cmu, dataset.evaluate_on=val, 5 observation draws; never the
# test split), 3 seeds. `joints kp 100 / kd 20`: the M-scaled law with the joints' ceilings lowered (omega 7
# rad/s, the root's kept), the joints' prediction closer to holding the pose; `on the root`: relative damping on
# the root's six coordinates, toward rest on the joints (dynamics.control.damping=relative_root). The 50 % rows
# drop half the frames in bursts (observation.dropout_rate, as reports/dropout.md; trained on the same rate): what a prediction that
# carries the velocity is worth across a gap, against holding the last observation. cKF a/b: Q/R = a/b
# (filter.ratio), as configs/ablation/ckf_ratios.yaml names them.
name: velocity_carry
title: "A prediction that carries the motion (validation subjects, 5 observation draws)"
metrics: [mpjpe, mpjpe_g, grp, pck, accel, gd, skating]
rows:
  - name: TRACE
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=none]
  - name: OSDCap
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias]
  - name: "OSDCap | M-scaled PD, relative damping"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_mass_scaled,
                dynamics.control.damping=relative]
  - name: "OSDCap | M-scaled PD, relative damping, joints kp 100 / kd 20"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_mass_scaled,
                dynamics.control.damping=relative, "dynamics.gains.kp_ceiling=[900,900,100]",
                "dynamics.gains.kd_ceiling=[60,60,20]"]
  - name: "OSDCap | M-scaled PD, relative damping on the root"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_mass_scaled,
                dynamics.control.damping=relative_root]
  - name: "cKF 1/1 | M-scaled PD, relative damping"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=classical_kf, filter.ratio=1,
                dynamics=pd_mass_scaled, dynamics.control.damping=relative]
  - name: "cKF 100/1 | M-scaled PD, relative damping"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=classical_kf, filter.ratio=100,
                dynamics=pd_mass_scaled, dynamics.control.damping=relative]
  - name: "cKF 1/100 | M-scaled PD, relative damping"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=classical_kf, filter.ratio=0.01,
                dynamics=pd_mass_scaled, dynamics.control.damping=relative]
  - name: "PD (only) | M-scaled PD, relative damping"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=pd_mass_scaled,
                dynamics.control.damping=relative]
  - name: "TRACE (held) | 50 % missing"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=none, dynamics=none,
                observation.dropout_rate=0.5]
  - name: "OSDCap | 50 % missing"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_inertia_bias,
                observation.dropout_rate=0.5]
  - name: "OSDCap | M-scaled PD, relative damping, 50 % missing"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_mass_scaled,
                dynamics.control.damping=relative, observation.dropout_rate=0.5]
  - name: "OSDCap | M-scaled PD, relative damping on the root, 50 % missing"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=kalmannet, dynamics=pd_mass_scaled,
                dynamics.control.damping=relative_root, observation.dropout_rate=0.5]
  - name: "cKF 1/1 | M-scaled PD, relative damping, 50 % missing"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=classical_kf, filter.ratio=1,
                dynamics=pd_mass_scaled, dynamics.control.damping=relative, observation.dropout_rate=0.5]
  - name: "cKF 1/100 | M-scaled PD, relative damping, 50 % missing"
    overrides: [dataset=cmu, dataset.evaluate_on=val, dataset.eval_draws=5, filter=classical_kf, filter.ratio=0.01,
                dynamics=pd_mass_scaled, dynamics.control.damping=relative, observation.dropout_rate=0.5]
