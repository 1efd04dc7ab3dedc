# No simulation: kinematics-only rows.
name: none
