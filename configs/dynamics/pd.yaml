# Meta-PD controller (eq. 7) + forward dynamics (eq. 1) with M^-1 from Pinocchio; contact forces (eq. 8).
# Defaults: the authors' loop (main.py, common/utils.py, common/networks.py). Each section builds one part
# (osdbench/simulators/dynamics.py lists them); these values are the only defaults: the constructors have none.
name: pd
inertia_bias: false
control:                         # the force law (osdbench/simulators/force_laws.py)
  joint_control: authors         # authors: qdd = (M^-1 + M^b) clamp(m_total (PD + lam') - h) | prescribed (ours
                                 # before parity: joints follow the PD acceleration, root by floating-base rows) | torque
  torque_scaling: mass_matrix    # joint_control=torque only: mass_matrix | total_mass
  force_clamp: [1500.0, 500.0, 100.0]   # per group: root translation / rotation / joints (authors)
  damping: absolute              # absolute: -kd qd (authors: a body moving at v trails its target by kd v / kp) |
                                 # relative: -kd (qd - the target's velocity) (reports/root_diagnosis.md) |
                                 # relative_root: relative on the root's six coordinates, absolute on the joints
                                 # (a fusing row's prediction carries a / (1 + a) of a constant velocity with
                                 # absolute, a = kp dt / kd, all of it with relative: reports/velocity_carry.md)
gains:                           # PD gains = ceiling * sigmoid(x / T), per group translation / rotation / joints
  # The authors' code initialises [25, 12, 1.6] / [1.5, 0.1, 0.05] (the paper's text says kp [30, 14, 1.9]).
  # With control.joint_control=prescribed the gains are accelerations per unit error: use [900]*3 / [60]*3.
  kp_ceiling: [25.0, 12.0, 1.6]
  kd_ceiling: [1.5, 0.1, 0.05]
  temperature: 0.5               # sigmoid(x / T) (authors: pd_temp 0.5)
  learnable: true                # the ceilings are trained (authors)
  per_coordinate: true           # one learned ceiling per coordinate, 66 each (authors: lim_p, lim_d) | false: per group
contacts:
  jacobian: authors              # authors: root-translation rows the identity (the ground pushes the pelvis), the
                                 # other 63 from OSDNet's head starting near zero | com: the centre of mass's
                                 # Jacobian in place of that identity (the ground carries the body at its centre
                                 # of mass: gravity cancels in every row) | predicted: all 66 from the head
                                 # starting at the rest pose's Jacobians (ours before issue 28) | pinocchio: exact
  grf_compensation: 0.15         # learnable double-support share removed from the ground force (authors' law only)
  no_slip: false                 # true: the feet in contact do not slide (the root's horizontal velocity corrected
                                 # after each frame's simulation; not in the authors' loop; reports/root_diagnosis.md)
  ground: none                   # each frame's estimate stood on the ground by its root height (not in the authors'
                                 # loop; docs/decisions.md): none | contacts: the feet the contact head puts down
                                 # on z = 0, weighted by its probabilities | lowest_foot: the lowest foot point on z = 0
  ground_point: lowest           # the height of a foot those rules put on z = 0: lowest: its lowest contact point |
                                 # mean: the mean of its three (ankle, foot, toe), the sole's middle
  support: authors               # how the contact probabilities weight the foot forces (eq. 8): authors: rho_c f_c
                                 # (the head starts at m g per foot: the body is held only while rho_l + rho_r = 1)
                                 # | shared: rho_c / max(rho_l + rho_r, support_floor) f_c, the load shared by the
                                 # feet and whole while any is down (not in the authors' loop; docs/decisions.md)
  support_floor: 0.1             # shared only: below this summed probability the load fades with it
integration:
  substeps: 2                    # the authors' two half-steps (dt/2)
  substep_error: reevaluate      # reevaluate: PD error against each sub-step's integrated pose (authors) | fixed
  pd_error: quaternion_vector    # the root rotation's PD error: quaternion_vector: the vector part of quat_target
                                 # quat^-1, sin(a/2) axis (authors: get_pose_error) | rotation_vector: a axis
  quat_mode: linear              # root rotation integration: linear q + 0.5 (w x q) dt, normalised (authors) | exp
  velocity_limit: 50.0           # |qd| clamp (m/s, rad/s), a safety net against divergence (not in the authors')
priors:                          # from Pinocchio, detached
  mass_regularization: 0.0       # added to diag(M) before inversion (the authors invert M as is: 0)
  root_angular_velocity: body    # how M and h read qd's root angular velocity: body: in the root frame, as RBDL's
                                 # floating base reads it in the authors' loop (their integrator turns the root by it
                                 # as a world-frame velocity: so does ours) | world: as the loop integrates it
  bias_velocity_scale: 0.1       # h(q, s qd): the authors evaluate Coriolis/centrifugal terms at 0.1 qd
  threads: 1                     # threads for the Pinocchio priors
