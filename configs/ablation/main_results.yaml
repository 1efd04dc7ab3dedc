# Tables 1-2 of the paper: TRACE vs OSDCap on a dataset (paper numbers: Human3.6M, Table 1, unless
# the dataset has its own entry under paper_by_dataset).
name: main_results
title: "Tables 1-2: main results"
metrics: [mpjpe, mpjpe_g, mpjpe_pa, pck, cps, grp, accel]
rows:
  - name: TRACE
    overrides: [filter=none, dynamics=none]
    paper: {mpjpe: 78.1, mpjpe_g: 152.7, mpjpe_pa: 62.5, pck: 88.3, cps: 169.1, grp: 125.9, accel: 19.2}
  - name: OSDCap
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias]
    paper: {mpjpe: 54.8, mpjpe_g: 132.8, mpjpe_pa: 39.8, pck: 95.5, cps: 197.7, grp: 119.1, accel: 8.4}
paper_by_dataset:
  fit3d:
    TRACE: {mpjpe: 85.4, mpjpe_g: 131.2, mpjpe_pa: 65.2, pck: 85.5, cps: 166.6, grp: 178.1, accel: 20.2}
    OSDCap: {mpjpe: 58.7, mpjpe_g: 73.8, mpjpe_pa: 42.6, pck: 96.7, cps: 209.4, grp: 47.2, accel: 8.2}
  sportspose:
    TRACE: {mpjpe: 97.3, mpjpe_g: 361.9, mpjpe_pa: 71.1, pck: 60.1, cps: 168.1, grp: 333.0, accel: 15.8}
    OSDCap: {mpjpe: 71.7, mpjpe_g: 113.6, mpjpe_pa: 52.4, pck: 68.8, cps: 190.0, grp: 90.2, accel: 10.9}
