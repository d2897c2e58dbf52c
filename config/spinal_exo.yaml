# Spinal exoskeleton device models and human torque generators (seed 001: Harant, Naef,
# Mombaur, "Multibody dynamics and optimal control for optimizing spinal exoskeleton design and
# support"). SI units. Read by exo_core.devices.{passive_hip, beam, misalignment, mtg} through
# exo_core.config.load("spinal_exo").

# Passive hip element, eqs. (6)-(8); prototype = Table 6 column O.
passive_hip:
  pretension: 0.30        # P, Table 6 O: 30 %; fraction of spring_travel (see passive_hip.py)
  lever_arm: 0.010        # B, Table 6 O: 10 mm
  roller_distance: 0.030  # C, Table 6 O: 30 mm
  profile_radius: 0.0075  # R, Table 6 O: 7.5 mm
  # Not given in seed 001 (S is "not optimised" and never stated). Our choice: with a 30 mm
  # spring travel the prototype preload is 9 mm, and S = 50 kN/m gives 6 N m at 30 deg, 18 N m
  # at 60 deg and 30 N m at 90 deg exo hip flexion (spring force 1.5 kN, spring at its travel
  # at 90 deg): tens of N m, the order of the PH torques of Fig. 5.
  stiffness: 50000.0      # S, N/m (our choice)
  spring_travel: 0.030    # m, reference of the % pretension (our choice)
  alpha_max: 2.0944       # rad (120 deg), flexion range over which (8) E > 0 is checked (our choice)
  optimisation_bounds:    # seed 001 section 5: R reached "the specified minimum value of 5 mm"
    profile_radius_min: 0.005

# Carbon fibre beams, eqs. (9)-(17), Table 2.
beam:
  radius: 0.00198         # r, Table 6 O: 1.98 mm
  count: 3                # "three carbon fiber beams running along the back" (section 3.2)
  # E: seed 001 gives none. Table 2's deviations scale linearly with EI (at fixed end position
  # both models give F proportional to EI), while their ratios across N and mean/std depend
  # only on the sweep. With the sweep in 1 deg steps the whole table (7 means, 7 stds) is
  # reproduced by one scale, EI = 2.17 N m^2 (least squares on N = 3 mean: factor 1.797 over
  # E = 100 GPa). With r = 1.98 mm that is E = 180 GPa (high-modulus CFRP rod; above the
  # 100-150 GPa of standard pultruded rods). Equivalent readings: E = 150 GPa with
  # r = 2.07 mm, or the three 1.98 mm beams with E = 60 GPa. See docs/figures/table2.txt.
  youngs_modulus: 1.8e11  # Pa, fitted to Table 2 (see above)
  polynomial_order: 8     # N used in seed 001's optimal control (section 3.2.2)
  table2_reach: 0.4       # m, Table 2: L_x = 0.4 cos x, L_y = 0.4 sin x
  table2_sweep_deg: [0, 50, 1]   # x = 0..50 deg; the 1 deg step is our reading (it fits best)
  table2_paper:           # Table 2, deviation of F [N], mean and std, N = 3..9
    orders: [3, 4, 5, 6, 7, 8, 9]
    mean: [10.3, 2.9, 1.1, 0.3, 0.1, 0.03, 0.03]
    std: [14.2, 4.1, 2.6, 0.7, 0.2, 0.05, 0.06]

# Misalignment regression, eqs. (22)-(23), Table 3 (angles in rad). torso = middle-trunk
# flexion theta_T^H, hip = human hip flexion theta_H^H.
misalignment:
  torso_connector: {constant: -0.0268, torso: 0.3549, hip: -0.1955}   # p_T^C, p_T^T, p_T^H
  exo_hip: {constant: 0.0963, torso: -0.4669, hip: 0.6527}            # p_H^C, p_H^T, p_H^H
  error_variance: [0.0019, 0.0053]   # Table 3 caption (rad^2), R^2 0.9653 and 0.9821

# The exoskeleton's built-in sensors on /exo/joint_states (seed 001 2.2: "the state of the
# exoskeleton was additionally recorded via the built-in sensors"): the passive hip elements'
# angles theta_H^E, rad. When a recording has them, the lift estimator drives the passive hip
# elements with the measured angle (mean of the sides); otherwise with eq. (23).
encoders:
  exo_hip: [exo_hip_r, exo_hip_l]

# Contact force limits, Table 4 (after Kozinc et al. 2021, seed 001 ref. [40]: average
# discomfort thresholds), shear = 0.6 x normal (friction coefficient 0.6).
contact_limits:
  friction_coefficient: 0.6
  pelvis: {normal: 162.40, shear: 97.44}   # N
  thigh:  {normal: 333.40, shear: 200.04}  # N
  torso:  {normal: 230.30, shear: 138.18}  # N

# Human muscle torque generators, eqs. (2)-(3). Angles are joint angles, flexion positive
# (CONTRACT.md). Source of every number below unless noted: the default "Gymnast" whole-body
# MTG table of the RBDL muscle addon (Millard2016TorqueMuscle.cc, table GymnastWholeBody,
# M. Millard; the MTG model of seed 001 refs. [23, 32]); columns: max isometric torque,
# max angular velocity, angle at one normalised active torque, active angular standard
# deviation, f^V at max eccentric velocity, f^V at half max concentric velocity, angle at zero
# passive torque, angle at one normalised passive torque. These are defaults before the
# per-subject fitting of seed 001 section 3.1.3, which rescales them.
# passive_damping (beta^P) is not given in seed 001: 0.1 is our choice.
joint_damping_eta: 0.1    # eta_i of eq. (2), not given in seed 001: our choice
mtg:
  hip:
    extension:
      {max_isometric_torque: 175.746, max_velocity: 9.02335, optimal_angle: 1.06465,
       active_width: 1.05941, eccentric_multiplier: 1.1, half_velocity_multiplier: 0.163849,
       passive_zero_angle: 0.79158, passive_one_angle: 1.5708, passive_damping: 0.1}
    flexion:
      {max_isometric_torque: 157.293, max_velocity: 9.18043, optimal_angle: 0.733038,
       active_width: 1.21999, eccentric_multiplier: 1.11905, half_velocity_multiplier: 0.25,
       passive_zero_angle: -0.0888019, passive_one_angle: -0.515207, passive_damping: 0.1}
  knee:
    extension:
      {max_isometric_torque: 285.619, max_velocity: 19.2161, optimal_angle: 0.942478,
       active_width: 0.509636, eccentric_multiplier: 1.13292, half_velocity_multiplier: 0.115304,
       passive_zero_angle: 2.00713, passive_one_angle: 2.70526, passive_damping: 0.1}
    flexion:
      {max_isometric_torque: 98.7579, max_velocity: 16.633, optimal_angle: 1.02974,
       active_width: 1.11003, eccentric_multiplier: 1.12, half_velocity_multiplier: 0.19746,
       passive_zero_angle: 0.0, passive_one_angle: -0.174533, passive_damping: 0.1}
  lumbar:
    # The addon notes its original lumbar omega_max were 1.0472 (ext) and 0.523599 (flex)
    # rad/s; its current table, used here, has 7.98695 and 19.2310.
    extension:
      {max_isometric_torque: 687.864, max_velocity: 7.98695, optimal_angle: 1.5506,
       active_width: 1.14543, eccentric_multiplier: 1.1, half_velocity_multiplier: 0.150907,
       passive_zero_angle: 0.306223, passive_one_angle: 1.35342, passive_damping: 0.1}
    flexion:
      {max_isometric_torque: 211.65, max_velocity: 19.2310, optimal_angle: 0.0,
       active_width: 6.28319, eccentric_multiplier: 1.1, half_velocity_multiplier: 0.150907,
       passive_zero_angle: 0.0, passive_one_angle: -0.785398, passive_damping: 0.1}
