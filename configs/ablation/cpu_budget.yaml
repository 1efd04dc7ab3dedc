# Beyond the paper: OSDCap trained inside the default profile's CPU budget (80 optimizer steps, ~70x fewer
# frame-steps than the authors' schedule; issues 23 and 28). Two training settings, each chosen on the validation
# subjects (docs/results.md, "OSDCap inside the CPU budget"), measured here on the test subjects:
# `lr 1e-3`: twice the authors' learning rate (trainer.lr; 2e-3 diverged on validation), so the 80 steps go
# further; `fresh draw per epoch`: each epoch trains on a new draw of the observation noise
# (dataset.train_draws=4, dataset.draw_schedule=per_epoch: the same windows and steps, reports/root_diagnosis.md);
# `mean point on the ground`: the lowest foot's mean point on z = 0 (the grounding table's row that meets the
# foot-height bar). `4 x the steps`: 320 optimizer steps (16 epochs, lr x 0.1 after 12) instead of the profile's 80,
# the length at which the validation learning curve of the two settings reaches 0.72 x the observation's MPJPE
# (docs/results.md). `PD (only), M-scaled`: the PD-only loop that tracks on its own (dynamics=pd_mass_scaled, not the
# authors' law) with the two settings at 4 x the steps (its validation curve: 0.88 x the observation's MPJPE at 320).
# `PD (Gaussian), M-scaled`: the same, tracking the Gaussian-smoothed observation (not chosen apart: the settings of
# the PD-only row). The authors' settings stay the default of every other table.
name: cpu_budget
title: "Inside the CPU budget: the learning rate, a fresh observation draw per epoch, 4 x the steps"
metrics: [mpjpe, mpjpe_g, grp, pck, accel, gd, skating, foot_float]
rows:
  - name: TRACE
    overrides: [filter=none, dynamics=none]
  - name: OSDCap
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias]
  - name: "OSDCap | lr 1e-3"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, trainer.lr=1.0e-3]
  - name: "OSDCap | fresh draw per epoch"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, dataset.train_draws=4, dataset.draw_schedule=per_epoch]
  - name: "OSDCap | lr 1e-3, fresh draw per epoch"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, trainer.lr=1.0e-3, dataset.train_draws=4,
                dataset.draw_schedule=per_epoch]
  - name: "OSDCap | lr 1e-3, fresh draw per epoch, mean point on the ground"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, trainer.lr=1.0e-3, dataset.train_draws=4,
                dataset.draw_schedule=per_epoch, dynamics.contacts.ground=lowest_foot,
                dynamics.contacts.ground_point=mean]
  - name: "OSDCap | 4 x the steps"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, trainer.max_epochs=16, "trainer.milestones=[12]"]
  - name: "OSDCap | lr 1e-3, fresh draw per epoch, 4 x the steps"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, trainer.lr=1.0e-3, dataset.train_draws=4,
                dataset.draw_schedule=per_epoch, trainer.max_epochs=16, "trainer.milestones=[12]"]
  - name: "PD (only), M-scaled | lr 1e-3, fresh draw per epoch, 4 x the steps"
    overrides: [filter=none, dynamics=pd_mass_scaled, trainer.lr=1.0e-3, dataset.train_draws=4,
                dataset.draw_schedule=per_epoch, trainer.max_epochs=16, "trainer.milestones=[12]"]
  - name: "PD (Gaussian), M-scaled | lr 1e-3, fresh draw per epoch, 4 x the steps"
    overrides: [filter=gaussian, dynamics=pd_mass_scaled, trainer.lr=1.0e-3, dataset.train_draws=4,
                dataset.draw_schedule=per_epoch, trainer.max_epochs=16, "trainer.milestones=[12]"]
