# Device numbers that CONTRACT.md (Devices) does not give. Read by exo_core.models.device_params
# through exo_core.config.load("devices"). SI units (m, kg, kg m^2, rad).

# Chairless chair (seed 000; noonee). CONTRACT.md fixes: pad 0.205 x 0.11 m, pad frame, leg-half
# lengths (lower 0.45, upper 0.42 m at the shortest settings; /recording/info gives the ones
# used), 1.0 kg per leg, upper-half joint on the pad underside at (0.06, 0, -0.03) and the
# marker plates. Our choices below: how the 1.0 kg of a leg splits over its three rigid parts,
# where their COMs are, and their inertias (thin rods / a thin plate).
chairless_chair:
  leg_mass: 1.0                 # CONTRACT.md: 1.0 kg per leg (pad included)
  mass_split:                   # our choice: fractions of leg_mass, sum 1
    seat: 0.25                  # pad, its shell and the bracket to the upper half
    upper: 0.40                 # upper half with the knee lock/damper
    lower: 0.35                 # lower half with its floor foot
  seat_com: [0.1025, 0.0, -0.02]  # pad frame: mid-length, 2 cm under the surface (our choice)
  rod_com_fraction: 0.5         # each half's COM at mid-length along its x (our choice)
  rod_radius: 0.015             # m, for the small inertia about each half's long axis
  seat_thickness: 0.03          # m, the pad modelled as a 0.205 x 0.11 x 0.03 box for inertia
  leg_plane_tolerance: 1.0e-6   # m, a floor point must lie in the leg's plane within this
  pad_rear_from_hip: 0.02       # m, default: pad rear edge this far below the hip joint centre
                                #   along the thigh (the seat sits under the buttock/upper thigh,
                                #   so the 0.42 m upper half reaches the knee; our choice, the lab
                                #   sets its own per seat condition)
  foot:                         # the lower half's foot on the floor (estimation/chair_legs.py):
                                #   contact muscles as under the soles, a 2 x 2 node grid centred
                                #   on the floor point. Our choice: a small rubber foot, 5 cm along
                                #   the leg plane and 4 cm across (noonee publishes no drawing);
    rows: 2                     #   friction 0.6 (rubber on a hard floor is 0.6-0.8; the lower end
    cols: 2                     #   so a slip is not hidden); strength per node 1 x body weight,
    length: 0.05                #   so the foot's cost is small next to the seat's and the muscles'
    width: 0.04                 #   (a strut carries what it must; the support limits it).
    friction_coefficient: 0.6
    node_strength_body_weight: 1.0

# Spinal exoskeleton (seed 001 section 3.2), reduced to the sagittal plane: 9 DoF = planar base
# (x, z, pitch) + 6 internal: hip passive element joint, thigh-interface slider (prismatic) and
# revolute, beam end axial and transverse displacement (two prismatics, seed 001's l_E7/l_E8:
# theta_T^E = atan(l_E8/l_E7)), torso-interface revolute. Both sides lumped as in seed 001
# (thigh bars and thigh interfaces carry the mass of both sides).
# Seed 001 gives only the total, 6.7 kg "derived from CAD models"; the split and all geometry
# below are OUR CHOICES (plausible for the prototype of seed 001 ref. [25]), not paper data.
spinal_exo:
  total_mass: 6.7               # seed 001 section 3.2
  masses:                       # sum 6.7 kg (a test checks it)
    pelvis_module: 3.2          # belt, hip frame, both passive hip elements, beam roots
    beams: 0.3                  # 3 carbon rods; fixed to the pelvis module (their bending
                                #   motion is not given a mass of its own)
    thigh_bars: 1.2             # both thigh bars
    thigh_sliders: 0.2          # both slider carriages
    thigh_cuffs: 0.4            # both thigh interfaces
    torso_connector: 0.4        # the slider riding on the beam ends
    torso_plate: 1.0            # torso interface (plate and straps)
  # Geometry in the exo_pelvis frame (origin on the exo hip axis, which is aligned with the
  # human hip joint centres at neutral; x forward, z up). Human-dependent lengths are set from
  # the subject in models/spinal.py (stated there).
  pelvis_com: [-0.12, 0.0, 0.06]
  pelvis_interface: [-0.12, 0.0, 0.05]    # on the sacrum, "a little below" L5/S1 (seed 001 3.1)
  beam_root: [-0.14, 0.0, 0.10]           # where the three beams leave the pelvis module
  torso_interface_below_shoulder: 0.05    # "slightly below the level of the shoulder joint"
  torso_plate_offset: [0.04, 0.0, 0.0]    # plate surface ahead of the beam end (on the back)
  torso_plate_com: [0.03, 0.0, 0.0]       # in the torso connector / plate frame
  thigh_interface_fraction: 0.8           # of thigh length below the hip: "slightly above the knee"
  thigh_bar_com_fraction: 0.45            # of the hip-to-cuff distance
  thigh_cuff_ahead: 0.07                  # cuff surface ahead of the femur axis (anterior thigh)
  thigh_cuff_lateral: 0.10                # r/l cuff marker frames outside the hip joint centres
  # Inertia shapes (our choice): modules as uniform boxes [dx, dy, dz] (m) about their COM; the
  # thigh bars and beams as thin rods of radius rod_radius along their length. The box y extents
  # span both sides (lumped); they only enter the out-of-plane inertia.
  boxes:
    pelvis_module: [0.12, 0.34, 0.15]
    thigh_sliders: [0.04, 0.30, 0.06]
    thigh_cuffs: [0.04, 0.30, 0.10]
    torso_connector: [0.04, 0.10, 0.06]
    torso_plate: [0.03, 0.25, 0.15]
  rod_radius: 0.01
  # Marker plates (x, y, z) in each marker segment's frame; for the thigh cuffs the middle
  # number is lateral, measured outward (toward -y on the right), as the chairless chair's
  # plates in CONTRACT.md; for pelvis and torso plates it is plain y. Our choice.
  marker_plates:
    exo_pelvis: [[-0.16, 0.06, 0.08], [-0.16, -0.06, 0.08], [-0.16, 0.0, 0.16]]
    exo_thigh_cuff: [[0.02, 0.03, 0.05], [0.02, 0.03, -0.05], [0.02, 0.06, 0.0]]
    exo_torso_plate: [[-0.06, 0.07, 0.0], [-0.06, -0.07, 0.0], [-0.06, 0.0, 0.10]]
