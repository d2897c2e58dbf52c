# Interface estimator (exo_core.estimation.estimator, exo_nodes.interface_estimator).
#
# Recruitment criterion: the brief asks for quadratic by default; seed 000 section 2.2 uses the
# polynomial criterion of power 3 ("cubic"), selectable here or with --criterion / the node's
# `criterion` parameter. Back-end: see exo_core.estimation.recruitment (fast | proxsuite | clarabel | osqp).
criterion: quadratic
backend: fast

# Contact-muscle strength of the seat VFPs, seed 000 eq. (1): S_ij = S0 [c1 + (i-1)(c2-c1)/39].
# These override config/contact.yaml's seat block for the estimator. c1 = 0.8, c2 = 1.2 is the
# gradient seed 000 found closest to the measured CoP (section 3.2). S0 = 20 N is the vertex of
# the support-CoP curve that `exo sweep --criterion quadratic` finds on the lab's comfort-height
# recording with that gradient (low 15 N, high 20 N; with seed 000's cubic criterion the comfort
# vertex is 10 N). Re-run the sweep after changing the model and update this value.
seat:
  s0: 20.0
  c1: 0.8
  c2: 1.2

# Coordinates no physiological muscle of config/muscles.yaml crosses (hip ab/adduction and
# rotation, lumbar bending/rotation, thoracic, neck, arms) get a pair of non-negative torque
# generators <joint>_flexion_mtg (+ direction) and <joint>_extension_mtg (- direction), named by
# exo_core.devices.mtg.coordinate_mtg_names (hip_adduction_r -> hip_adduction_r_flexion_mtg)
# of this strength, so that every joint row of the equilibrium has an actuator and the pelvis
# residuals stay for what no real force can supply. 200 N m is of the order of the strongest
# isometric hip and trunk torques (Anderson et al. 2007), so they are recruited like muscles.
torque_generator_strength_nm: 200.0

# A foot carries ground-contact muscles while its heel and toe are within this height of the
# floor (quiet sitting keeps both feet flat; a lifted foot must not pull on the floor model).
foot_contact_height_m: 0.05

# Estimation mode (issue 10): predictive = seed 000's (no plate or mat force enters the solve;
# `exo sweep` and design studies), measured = /force_plate/feet and /force_plate/exo enter the
# recruitment objective as measurements weighted by their noise (estimation/measurements.py;
# never hard constraints), auto = measured when the recording has plates.
mode: auto
measured:
  plates:
    # The measurements' weights: what a reading may differ from the model's prediction of it.
    # Forces: of the order of a strain-gauge plate's specified accuracy (AMTI OR6-7: ~0.1-0.2 %
    # of a 2-4.4 kN range, i.e. 2-9 N); our choice, not the lab's value. Moments about the plate
    # origin: the model can only place the load where its contacts are, so the sd is the load
    # times the placement uncertainty: feet ~300 N x 1 cm (the fitted soles) = 3 N m; exo
    # ~450 N x 1 cm (the chair feet at the fitted floor points) ~ 5 N m. Measured trade-off
    # (docs/notes/h10-chair.md): a looser exo moment (20 N m) saves solver iterations (CPU
    # median 2.8 -> 2.0 ms) but loosens the seat's CoP (row-thirds error 0.047 -> 0.065 on an
    # unseen recording); a tighter one (1 N m) costs 3.2 ms for 0.044.
    feet: {force_sd_n: 3.0, moment_sd_nm: 3.0}
    exo: {force_sd_n: 3.0, moment_sd_nm: 5.0}
  # Each mat's centre of pressure (its first moments: gain and creep cancel out of it) as two
  # rows per loaded pad, sum (x_i - x_mat) f_i + e = 0, with e's sd = cop_sd_m x the mat's load.
  # 1 cm: the placement uncertainty of a mat on its pad (our choice), ~3 cells; the plates fix
  # how much the seat carries, the mats where on the pad it sits. null: the mats are not used.
  mats: {cop_sd_m: 0.01}

# Approximate-time pairing of mat frames with fitted joint states (exo_core.estimation.pairing).
pairing:
  tolerance_ms: 6.0       # just over half the 100 Hz joint-state period
  mat_tolerance_ms: 2.0   # right/left frames of one acquisition
  left_mat: auto          # auto | required | mirror (CONTRACT.md: right only = mirrored left)
  # Accelerations: slope of the least-squares line through the velocities of the paired joint
  # state and the 2 h before it (estimation/pairing.py). Causal: no frame waits for later joint
  # states (no publication delay); the acceleration lags instead: the fitter's rates are 42 ms
  # late (half a frame + the 6 Hz Butterworth's 37.5 ms) and the line's slope is that of its
  # centre, h joint states back: 42 + 10 h ms at 100 Hz, 162 ms at h = 12 (-3 dB of the
  # acceleration's response 2.3 Hz; 4.3 Hz at h = 5). Fit noise differentiated twice: the sd
  # falls about as the window^-2.5. Measured on held-out recordings (docs/notes/s8-hipsd.md,
  # quiet-sitting hip-moment sd, live graph, N m, h = 5 -> 12): S4 comfort 21 2.43 -> 1.42 (the
  # truth's own sway 1.22), S2 low 22 1.43 -> 0.71, S5 high 23 1.55 -> 0.79, S3 high 41 2.07 ->
  # 1.32, S4 low 42 1.97 -> 1.33; the sit-downs' hip error vs truth no worse (S3 high 41: 4.04 ->
  # 3.92 N m RMS).
  # The bar (issue 10 item 4): <= 1.5 N m. A Pairer made without h takes this one.
  acceleration_half_window: 12
