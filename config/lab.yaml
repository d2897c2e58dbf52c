# The simulated lab (exo_core.lab): scenarios, postures, soft tissue, sensors.
# Read through exo_core.config.load("lab") by exo_core.lab.settings. SI units, angles in degrees
# where the key says _deg. "Our choice" marks numbers no source fixes; they are set to give the
# behaviour seed 000 reports (about 60 % of body weight on the exoskeleton at low and comfort,
# less at high; the high seat tends to slip).

seed: 7                       # default --seed of `exo simulate`
start_ns: 1700000000000000000 # stamp of /recording/info (= the trial start); fixed for bit-identical files
dynamics_rate_hz: 100         # coarse grid on which the seat sinking and the chair legs are solved,
                              # then interpolated by C2 splines (sway is 0.1-0.5 Hz, so a 100 Hz
                              # cubic spline is exact to ~1e-9 of its amplitude)

chairless_chair:
  default_subject: C1         # seed 000 section 2: male, 1.63 m, 73.8 kg
  default_duration: 15.0
  phases:                     # s; quiet sitting fills the rest of --duration (>= 10 s at 15 s)
    calibration: 2.0          # static standing, every joint angle 0 (CONTRACT.md, Markers)
    settle: 0.5
    sit_down: 2.5
  load_onset: 0.35            # the seat starts taking load at this fraction of the sit-down
  exo_lengths: {lower: 0.45, upper: 0.42}   # seed 000: both halves at their shortest settings
  exo_reference_height: 1.63  # ... for its 1.63 m subject; taller subjects get halves x height/1.63 (our rule)
  # Balance: the subject leans the trunk (lumbar flexion added to the condition's) so that the
  # feet's centre of pressure sits this far ahead of the ankles in the nominal sitting posture
  # (our choice: mid-foot; the chairless chair is a work seat, used leaning toward a bench).
  feet_cop_ahead_of_ankle: 0.06
  # The lower halves stand on the `exo` plate at a fixed floor point under the seat's nominal
  # centre of pressure (computed by the lab, given in /recording/info as the exo plate origin):
  # with the hinged pad and a small foot the strut carries the seat load without tipping.
  # The pad is strapped under the thigh and conforms to it: the lab treats the pad-upper-half
  # junction as a hinge, so the pad's pose follows the thigh (placement below) and the two
  # halves close the loop from the pad joint to the fixed floor point (models/chair.py).
  standing_pad: {rear_from_hip: -0.05, pitch_deg: 0.0}
  # Postures per seat height (our choice, consistent with seed 000 Fig. 1: lower seats bend the
  # knees more and keep the thigh near horizontal; the high seat pitches the thigh, and so the
  # seat, forward-down: a vertical seat load then needs shear tan(seat inclination) of the normal
  # load, ~0.45 at high (20 deg thigh + 4 deg pad pitch), just under the friction the estimator
  # assumes (0.5): the seat tends to slip, and a lower friction (--effect friction=...) slips.
  # The high seat's pad also meets the thigh at an angle, so its front part carries less: the
  # contact area shrinks (~630 of 800 cells vs all 800 at low and comfort) and the peak rises).
  #   thigh_pitch_deg: thigh below the horizontal (hip -> knee), = seat inclination
  #   shank_lean_deg: knee ahead of the ankle (the feet stay flat where they stood)
  #   pelvis_pitch_deg (negative = posterior tilt), lumbar_deg, thoracic_deg, arm_deg (arms
  #   forward of vertical: a working posture at a bench)
  #   pad: rear_from_hip (m, pad rear edge below the hip joint centre along the thigh; negative
  #   = under the buttock), pitch_deg (positive = front edge away from the thigh: less contact
  #   at the front)
  #   seat_share: vertical seat load / body weight (seed 000: ~60 % at low and comfort)
  conditions:
    low:
      thigh_pitch_deg: 2.0
      shank_lean_deg: 14.0
      pelvis_pitch_deg: -8.0
      lumbar_deg: 12.0
      thoracic_deg: 4.0
      arm_deg: 35.0
      pad: {rear_from_hip: -0.04, pitch_deg: -1.0}
      seat_share: 0.60
    comfort:
      thigh_pitch_deg: 12.0
      shank_lean_deg: 13.0
      pelvis_pitch_deg: -6.0
      lumbar_deg: 10.0
      thoracic_deg: 3.0
      arm_deg: 35.0
      pad: {rear_from_hip: -0.05, pitch_deg: 0.0}
      seat_share: 0.60
    high:
      thigh_pitch_deg: 20.0
      shank_lean_deg: 16.0
      pelvis_pitch_deg: -3.0
      lumbar_deg: 6.0
      thoracic_deg: 2.0
      arm_deg: 35.0
      pad: {rear_from_hip: -0.07, pitch_deg: 4.0}   # front lifts off: smaller contact, higher peak
      seat_share: 0.45        # seed 000: less support at the high seat (our value)
  # Physiological sway in quiet sitting: RMS per channel, 0.1-0.5 Hz (the brief; seated postural
  # sway is of a few mm / tenths of a degree, e.g. Kyvelidou et al. 2009 for sitting CoP).
  sway:
    band_hz: [0.1, 0.5]
    components: 4
    onset_s: 1.0              # ramp-in after the sit-down ends
    # thigh and shank: absolute segment angles (0.35 deg of thigh ~ 2.4 mm of hip motion)
    rms: {thigh_deg: 0.35, shank_deg: 0.2, pelvis_pitch_deg: 0.4, lumbar_deg: 0.6, thoracic_deg: 0.3, arm_deg: 1.0}
  plates:                     # origins (top-surface centres) in world; top surfaces flush with the floor
    feet: [0.07, 0.0, 0.0]    # under both feet (soles from 0.056 m behind to 0.19 m ahead of the ankles)
    # exo: under both chair-leg bases, x = the legs' floor point (see above), y = 0, z = 0
  slip:
    # When the shear the posture asks for exceeds mu x normal load, the thigh slides forward over
    # the pad (the pad ends up further back under the thigh) by this much per unit of excess
    # ratio (excess / (mu N)), at most `max` (our choice: a few cm, what a user tolerates before
    # re-seating).
    per_excess: 0.05
    max: 0.03
  exo_friction:
    viscous_per_coulomb: 0.5  # s/rad: viscous coefficient (N m s/rad) per N m of Coulomb torque (our choice)
    smoothing_rad_s: 0.02     # Coulomb law smoothed as tanh(omega / this)
    drive_stiffness: 400.0    # N m/rad between knee and encoder (belt/damper compliance; our choice)
  payload_on_trunk_upper: [0.10, 0.0, 0.12]   # where the unmodelled payload sits (trunk_upper frame)

# Soft tissue of the posterior thigh on the pad (exo_core.lab.soft_contact).
tissue:
  # Small-strain compressive modulus of thigh/buttock soft tissue: in vivo indentation gives
  # about 10-30 kPa (e.g. Todd & Thacker 1994, J. Rehabil. Res. Dev. 31:111; Makhsous et al.
  # 2008 for the seated thigh); 15 kPa, stiffening exp(alpha strain) with alpha 3 (our choice
  # within the reported range, so that peak seat pressures stay near the 2 N/cm^2 discomfort
  # threshold of seed 000 [15] at comfort).
  modulus_pa: 15000.0
  thickness_m: 0.03          # soft tissue over the femur under the thigh (our choice)
  stiffening: 3.0
  # Posterior thigh as a cone: radius at the hip and at the knee. Thigh circumference of a
  # 1.63 m, 73.8 kg male is about 0.50 m proximal and 0.38 m above the knee (anthropometric
  # surveys, e.g. ANSUR II medians scaled), radius = circumference / 2 pi; the posterior surface
  # is flatter than the circle at the hip (0.075 m used) and tapers toward the knee.
  radius_at_hip_m: 0.075
  radius_at_knee_m: 0.055

sensors:
  clocks:                     # rate (CONTRACT.md), stamp jitter (std), first sample offset
    markers: {rate_hz: 100.0, jitter_s: 0.0002, offset_s: 0.003}
    mats: {rate_hz: 60.0, jitter_s: 0.0005, offset_s: 0.007}
    plates: {rate_hz: 1000.0, jitter_s: 0.00002, offset_s: 0.0005}
    encoders: {rate_hz: 100.0, jitter_s: 0.0002, offset_s: 0.005}
  markers:
    noise_m: 0.001            # ~1 mm (the brief; passive optical systems reach 0.5-1 mm)
    # Soft-tissue artefact (lab/marker_layout.py ClusterArtefact): each thigh and shank brace
    # moves as one rigid body relative to its bone, linearly with its side's hip and knee
    # angles (one random direction per joint, magnitude within +-50 %), zero in the static
    # trial. Rigid: Andersen et al. 2012 (Gait Posture 35:606, bone pins) found the cluster
    # artefact governed by rigid translations and rotations rather than deformation.
    # Amplitude: Benoit et al. 2006 (Gait Posture 24:152, bone pins) report knee errors up to
    # 4.4 deg and 13 mm in walking (~1 rad of knee motion, impacts, both segments); Leardini et
    # al. 2005 (Gait Posture 21:212) review the artefact as largest on the thigh. These trials
    # are slow and quasi-static; ours per brace and per rad of each joint: 2 mm and 1.5 deg,
    # i.e. ~2-8 mm and ~2-6 deg in the deepest chair posture (hip ~1.3, knee ~1.7 rad).
    soft_tissue_artefact:
      m_per_rad: 0.002
      rad_per_rad: 0.026
      # Weights of the (anterior, left, proximal) segment-frame components of the random
      # directions: Barre et al. 2017 (J Biomech 62:21, 40-marker sets in gait) found the
      # main modes to be the proximal-distal translation and the rotation about the
      # medial-lateral axis on the thigh, the proximal-distal and anterior-posterior
      # translations on the shank (no dominant shank rotation: isotropic).
      axes:
        thigh: {translation: [0.5, 0.5, 1.0], rotation: [0.5, 1.0, 0.5]}
        shank: {translation: [1.0, 0.5, 1.0], rotation: [1.0, 1.0, 1.0]}
    occlusion_rate_hz: 0.05   # per marker
    occlusion_mean_s: 0.3
    occlusion_nan_fraction: 0.3
    occlusion_free_s: 0.5
    resolution_m: 7.62939453125e-06   # 2^-17 m (~8 um): the system's fixed-point output (our assumption)
    # Rigid braces of three markers (seed 001 sec. 2.1: "clusters of three on rigid braces",
    # "the distance between the markers on the cluster was small"). Our assumption of a small
    # brace plate: markers 3.5-6 cm apart, spread as a triangle (a maker does not mount them
    # in a line, which would hide the rotation about it), on posts of slightly different
    # heights. Each brace is strapped where it fits, within +-2.3 cm per axis of its nominal
    # place (centroid sd 2.3/sqrt(3) = 1.33 cm, config/marker_protocol.yaml).
    brace:
      standoff_m: 0.06          # brace centre this far outside the segment axis (lateral / posterior)
      placement_m: 0.023
      radius_m: [0.02, 0.035]   # marker distance from the brace centre
      angle_jitter_deg: 25.0    # bearings 120 deg apart, +- this
      height_m: 0.005
  mats:
    # XSensor PX100-class mats (seed 000 used a PX200:20.40.05): our assumption of a calibrated
    # range up to 200 mmHg = 26.7 kPa (saturation), a 0.5 kPa display threshold (the brief),
    # noise ~0.1 kPa, a 16 Pa (0.12 mmHg) reading resolution, 2 % fixed cell-to-cell gain spread.
    noise_pa: 100.0
    threshold_pa: 500.0
    saturation_pa: 26664.0
    resolution_pa: 16.0
    cell_gain_spread: 0.02
    creep_reference_s: 1.0    # creep grows with log10(1 + loading time / this)
  plates:
    force_noise_n: 0.5        # Kistler-class plate noise (our assumption)
    moment_noise_nm: 0.05
    force_resolution_n: 0.015625     # 2^-6 N: amplifier/ADC step (our assumption, below the noise)
    moment_resolution_nm: 0.001953125  # 2^-9 N m
  encoders:
    counts_per_turn: 16384    # 14-bit absolute encoder at the exo knee (our assumption)
