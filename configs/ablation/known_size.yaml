# Beyond the paper: how much of the global error is the monocular scale ambiguity, and what the loop does with the
# rest (issues 23 and 28). The benchmark's observation places a subject of body size s at 1 / s of its distance
# (observation.depth_scale_gain: 1, an estimator that assumes an average body), so its root path is 1 / s long.
# `known size` (model.root_scale=subject, ours) multiplies the observation's root x, y by s, the size of the bones
# the loop already reads (model.skeleton=subject), before any row reads it: exact on this benchmark by construction
# (the observation draws the ambiguity from the same s); on real data only as good as the subject's measured size.
# `TRACE | known size` is that correction alone (no loop); each loop row beside it says what the loop adds.
# The authors' loop has one learned skeleton and cannot do this (docs/decisions.md). `the two settings`: lr 1e-3
# and a fresh observation draw per epoch (reports/cpu_budget.md), the same 80 steps. The last row adds what each
# other bar of issue 23 took (reports/cpu_budget.md): 4 x the steps (320) and the lowest foot's mean point on the
# ground (reports/grounding.md): every one of those settings named, none the default.
name: known_size
title: "The scale ambiguity: the observation's root path rescaled by the subject's known size"
metrics: [mpjpe, mpjpe_g, grp, pck, accel, gd, skating]
rows:
  - name: TRACE
    overrides: [filter=none, dynamics=none]
    paper: {mpjpe: 78.4, mpjpe_g: 153.9, pck: 88.1, grp: 128.2, accel: 19.7}
  - name: "TRACE | known size"
    overrides: [filter=none, dynamics=none, model.root_scale=subject]
  - name: "cKF 1/1"
    overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias]
    paper: {mpjpe: 59.9, mpjpe_g: 117.6, pck: 94.8, grp: 100.1, accel: 6.5}
  - name: "cKF 1/1 | known size"
    overrides: [filter=classical_kf, filter.ratio=1, dynamics=pd_inertia_bias, model.root_scale=subject]
  - name: "PD (only), M-scaled"
    overrides: [filter=none, dynamics=pd_mass_scaled]
  - name: "PD (only), M-scaled | known size"
    overrides: [filter=none, dynamics=pd_mass_scaled, model.root_scale=subject]
  - name: OSDCap
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias]
    paper: {mpjpe: 54.0, mpjpe_g: 111.0, pck: 95.9, grp: 94.8, accel: 8.7}
  - name: "OSDCap | known size"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, model.root_scale=subject]
  - name: "OSDCap | known size, the two settings"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, model.root_scale=subject, trainer.lr=1.0e-3,
                dataset.train_draws=4, dataset.draw_schedule=per_epoch]
  - name: "OSDCap | known size, the two settings, 4 x the steps, the foot's mean point on the ground"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, model.root_scale=subject, trainer.lr=1.0e-3,
                dataset.train_draws=4, dataset.draw_schedule=per_epoch, trainer.max_epochs=16, "trainer.milestones=[12]",
                dynamics.contacts.ground=lowest_foot, dynamics.contacts.ground_point=mean]
