# Issue 28: half the observations missing (observation.dropout_rate=0.5, in bursts; trained at that rate), on the
# test subjects, with a prediction that carries the root's motion across a gap: the M-scaled PD (the loop that
# tracks on its own) damped toward its target's velocity on the root and toward rest on the joints
# (dynamics.control.damping=relative_root; reports/velocity_carry.md, where it was chosen on the validation
# subjects: with relative damping on the joints too OSDCap diverges in training at 50 % missing). The row with
# every frame observed says what the change costs there. The last row also takes the damping reference on the
# first frame observed after a gap from the prediction (model.reference_after_gap=prediction; chosen on the
# validation subjects, docs/results.md). reports/dropout.md has the other rates and rows.
name: dropout_prediction
title: "Half the frames missing: a prediction that carries the root (test subjects)"
metrics: [mpjpe, mpjpe_g, grp, pck, accel, gd, skating]
rows:
  - name: "TRACE (held) 50%"
    overrides: [filter=none, dynamics=none, observation.dropout_rate=0.5]
  - name: "OSDCap 50%"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, observation.dropout_rate=0.5]
  - name: "OSDCap, M-scaled PD 50%"
    overrides: [filter=kalmannet, dynamics=pd_mass_scaled, observation.dropout_rate=0.5]
  - name: "OSDCap, M-scaled PD, relative damping on the root 50%"
    overrides: [filter=kalmannet, dynamics=pd_mass_scaled, dynamics.control.damping=relative_root,
                observation.dropout_rate=0.5]
  - name: "OSDCap, M-scaled PD, relative damping on the root 0%"
    overrides: [filter=kalmannet, dynamics=pd_mass_scaled, dynamics.control.damping=relative_root]
  - name: "OSDCap, M-scaled PD, relative damping on the root, reference after a gap from the prediction 50%"
    overrides: [filter=kalmannet, dynamics=pd_mass_scaled, dynamics.control.damping=relative_root,
                model.reference_after_gap=prediction, observation.dropout_rate=0.5]
