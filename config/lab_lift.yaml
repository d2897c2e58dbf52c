# The spinal-lift scenario of the simulated lab (exo_core.lab.lift, lift_motion, lift_exo,
# lift_session).
# Seed 001 (Harant, Naef, Mombaur): stoop lifts of five subjects, a 10 kg box from a 0.3 m
# pedestal, three phases (section 4). Read through exo_core.config.load("lab_lift"). SI units;
# keys ending in _deg are degrees. "Our choice" marks numbers no source fixes. Sensor clocks,
# noise, marker clusters and the default seed/start stamp are shared with the chair scenario
# (config/lab.yaml `sensors`).

default_subject: S1
default_condition: stoop

box:
  mass: 10.0              # seed 001 section 2.1: "A 10 kg box"
  pedestal_height: 0.30   # seed 001 section 2.1: "on a 0.3 m high pedestal"
  # Our choice: a 0.30 m deep, 0.30 m high box whose handle bars run across it (along y) at the
  # height of its centre of mass, so that each hand grips where its arm's sagittal plane crosses
  # the bar (the arms have flexion DoFs only) and a level box held at its handles needs no
  # couple from the hands. The box stays level in the lift (the handles turn in the hands).
  depth: 0.30
  height: 0.30
  gap_ahead_of_toes: 0.04 # "directly in front of the subjects": front of the feet to box (our choice)

# Trial timing, s (our choice; seed 001 gives no durations). calibration: static standing with
# every joint angle 0 (CONTRACT.md, Markers); quiet: standing still; bend = phase 1 (upright to
# the box), build_up = phase 2 (hands on the handles, handle force 0 -> box weight), lift =
# phase 3 (lift-off to upright holding the box), hold: standing with the box.
phases:
  calibration: 2.0
  quiet: 0.5
  bend: 1.6
  build_up: 0.8
  lift: 1.6
  hold: 1.0

# Posture at the grasp (the end of phase 1) per condition. knee_deg: knee flexion ("stoop lift
# means ... as little knee flexion as possible", seed 001 2.1); the trunk flexion and the hips'
# shift back are then solved so that the hands reach the handles with the arms at `reach` of
# their length and the centre of pressure with the box in the hands is at `balance_x` ahead of
# the ankles. Shares split the trunk flexion (pelvis pitch + lumbar + thoracic) between the
# joints; the neck looks down by neck_share of it (the head is not kept level).
conditions:
  stoop: {knee_deg: 12.0, lumbar_share: 0.40, thoracic_share: 0.15}
  squat: {knee_deg: 95.0, lumbar_share: 0.30, thoracic_share: 0.10}
  free:  {knee_deg: 45.0, lumbar_share: 0.35, thoracic_share: 0.12}
reach: 0.97               # shoulder-grip distance / (upper arm + grip length) at the grasp (our choice)
balance_x: 0.05           # m ahead of the ankle joints (mid-foot; the soles span about -0.06..0.20 m)
neck_share: 0.35
# Per-subject style (seed 001 section 5: S4 "was the only one to perform the stoop lift with his
# back strongly flexed and without knee flexion"): factors on a condition's knee flexion and
# lumbar share, per subject and condition. Others at 1 (our choice).
subject_style:
  S4:
    stoop: {knee_factor: 0.0, lumbar_factor: 1.25}
# Standing with the box after the lift (end of phase 3): upper arms and elbows (our choice: box
# held in front of the thighs with the forearms pointing forward-down).
carry: {shoulder_deg: 10.0, elbow_deg: 50.0}

# /box/handle_force: the hands' total force on the box (WrenchStamped, frame world); its torque
# is the moment about the world origin (the frame's origin), which fixes the line of action:
# the force acts at the grip midpoint (= box COM), so each handle carries half of it.
#
# Force plates: origin = centre of the top surface, world (CONTRACT.md). `feet` flush with the
# floor under both feet; `box` on top of the pedestal under the box, its x set from the box
# position, so only `feet` is listed here.
feet_plate: [0.07, 0.0, 0.0]

# The inelastic grasp impact of seed 001 eq. (26) is not simulated: the hands reach the handles
# with zero velocity (minimum-jerk approach), so no impulse occurs.

# /exo/joint_states (exoskeleton encoders), names and units:
#   exo_hip_r, exo_hip_l   rad: exo hip (passive hip element) angle theta_H^E, seed 001 eq. (23)
#   exo_beam_deflection    rad: torso-connector deflection theta_T^E = atan(l_E8/l_E7), eq. (22)
#   exo_beam_slider        m:   connector travel along the beams: beam length minus its value in
#                               the standing calibration posture
encoders:
  names: [exo_hip_r, exo_hip_l, exo_beam_deflection, exo_beam_slider]
  slider_resolution_m: 1.0e-5   # linear encoder of the beam slider (our choice)

# The beam load acts on the connector normal to the beams at their end (the connector rolls
# along them, seed 001 3.2.2), fixed in lab/lift_exo.py; the beams are solved with the
# polynomial of order spinal_exo.yaml beam.polynomial_order on a grid of beam_grid_hz (times
# the inertia effect's speed factor) and interpolated by cubic splines: the postures follow
# minimum-jerk profiles of >= 1.6 s, on which a 25 Hz cubic spline is exact to ~1e-5 of the
# peak torque (measured: 1.3e-4 of 22 N m for S1; the plates do not depend on it).
beam_grid_hz: 25.0

# Beam end deflection: `kinematic` = the direction of the clamp-connector line under the rigid
# coupling of seed 001 3.3 (the default: with it the lumbar reductions come out at the order of
# Table 5 column O); `regression` = seed 001 eq. (22) with the middle-trunk flexion read as the
# lumbar joint angle (devices/misalignment.py): in these stoops it stays within a few degrees
# of zero and turns negative when the hips flex more than the back, so the beams give ~0 N m
# (CLBL -1.6 to -3.7 % for S1..S5: the torso plate outweighs them). The exo hip angle always
# comes from eq. (23).
beam_deflection: kinematic

# Unmodelled payload (effect `payload`): a point-like mass on the upper trunk, trunk_upper frame.
payload_on_trunk_upper: [0.10, 0.0, 0.12]
