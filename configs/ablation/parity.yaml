# Parity with the authors' loop, one step at a time (the paper's method as the authors built it).
# Row k = the authors' choices for the first k steps, ours-before for the rest; the last row is the default.
# Each row's overrides are spelled out: `osdbench run <overrides>` reruns one row.
name: parity
title: "Parity: from our first implementation to the authors' loop, one step at a time"
metrics: [mpjpe, mpjpe_g, mpjpe_pa, pck, grp, accel, gp, gd, skating]
rows:
  - name: "OSDCap ours-before"
    overrides: ["filter=kalmannet", "dynamics=pd_inertia_bias", "character.inertia=shapes", "dynamics.control.joint_control=prescribed", "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]", "dynamics.integration.substep_error=fixed", "dynamics.integration.quat_mode=exp", "model.reset.rule=ours", "dynamics.priors.bias_velocity_scale=1.0", "model.learn_bone_lengths=false", "model.complementary_alpha=null", "model.observation_noise=0", "filter.dropout=0", "filter.init_weight_std=1e-4", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.gain_input=compact", "model.innovation=linear"]
    seeds: [0, 1, 2]
  - name: "cKF_1/1 ours-before"
    overrides: ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias", "character.inertia=shapes", "dynamics.control.joint_control=prescribed", "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]", "dynamics.integration.substep_error=fixed", "dynamics.integration.quat_mode=exp", "model.reset.rule=ours", "dynamics.priors.bias_velocity_scale=1.0", "model.learn_bone_lengths=false", "model.complementary_alpha=null", "model.observation_noise=0", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.innovation=linear"]
    seeds: [0, 1, 2]
  - name: "OSDCap + authors inertia"
    overrides: ["filter=kalmannet", "dynamics=pd_inertia_bias", "dynamics.control.joint_control=prescribed", "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]", "dynamics.integration.substep_error=fixed", "dynamics.integration.quat_mode=exp", "model.reset.rule=ours", "dynamics.priors.bias_velocity_scale=1.0", "model.learn_bone_lengths=false", "model.complementary_alpha=null", "model.observation_noise=0", "filter.dropout=0", "filter.init_weight_std=1e-4", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.gain_input=compact", "model.innovation=linear"]
  - name: "cKF_1/1 + authors inertia"
    overrides: ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias", "dynamics.control.joint_control=prescribed", "dynamics.gains.kp_ceiling=[900,900,900]", "dynamics.gains.kd_ceiling=[60,60,60]", "dynamics.integration.substep_error=fixed", "dynamics.integration.quat_mode=exp", "model.reset.rule=ours", "dynamics.priors.bias_velocity_scale=1.0", "model.learn_bone_lengths=false", "model.complementary_alpha=null", "model.observation_noise=0", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.innovation=linear"]
  - name: "OSDCap + authors dynamics"
    overrides: ["filter=kalmannet", "dynamics=pd_inertia_bias", "model.learn_bone_lengths=false", "model.complementary_alpha=null", "model.observation_noise=0", "filter.dropout=0", "filter.init_weight_std=1e-4", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.gain_input=compact", "model.innovation=linear"]
  - name: "cKF_1/1 + authors dynamics"
    overrides: ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias", "model.learn_bone_lengths=false", "model.complementary_alpha=null", "model.observation_noise=0", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.innovation=linear"]
  - name: "OSDCap + learned bones"
    overrides: ["filter=kalmannet", "dynamics=pd_inertia_bias", "model.complementary_alpha=null", "model.observation_noise=0", "filter.dropout=0", "filter.init_weight_std=1e-4", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.gain_input=compact", "model.innovation=linear"]
  - name: "cKF_1/1 + learned bones"
    overrides: ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias", "model.complementary_alpha=null", "model.observation_noise=0", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.innovation=linear"]
  - name: "OSDCap + gain head and observation"
    overrides: ["filter=kalmannet", "dynamics=pd_inertia_bias", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.gain_input=compact", "model.innovation=linear"]
  - name: "cKF_1/1 + gain head and observation"
    overrides: ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0", "model.state_input=compact", "model.innovation=linear"]
  - name: "OSDCap + authors network inputs"
    overrides: ["filter=kalmannet", "dynamics=pd_inertia_bias", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0"]
  - name: "cKF_1/1 + authors network inputs"
    overrides: ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias", "trainer.loss.form=paper", "dataset.align=window", "eval_from_frame=0"]
  - name: "OSDCap + authors loss"
    overrides: ["filter=kalmannet", "dynamics=pd_inertia_bias", "dataset.align=window", "eval_from_frame=0"]
  - name: "cKF_1/1 + authors loss"
    overrides: ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias", "dataset.align=window", "eval_from_frame=0"]
  - name: "OSDCap + paper protocol (all authors)"
    overrides: ["filter=kalmannet", "dynamics=pd_inertia_bias"]
    seeds: [0, 1, 2]
  - name: "cKF_1/1 + paper protocol (all authors)"
    overrides: ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias"]
    seeds: [0, 1, 2]
