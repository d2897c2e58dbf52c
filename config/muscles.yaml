# Physiological actuators of the recruitment problem (exo_core.estimation.muscles).
#
# Moment arms are polynomials in the joint angle q (rad), r(q) = c0 + c1 q + c2 q^2, signed in
# the contract's convention: positive = the muscle's tension produces a positive (flexion /
# dorsiflexion) moment about that coordinate. Angles: flexion positive at hip, knee, lumbar;
# dorsiflexion positive at the ankle.
#
# SOURCES. All values are written from the engineer's memory of the cited papers, not copied
# from the papers or from OpenSim files: treat them as representative magnitudes to be checked
# against the originals before any quantitative claim.
#  - Max isometric forces of the leg muscles: Rajagopal et al. 2016, IEEE TBME 63(10)
#    ("Full-body musculoskeletal model for muscle-driven simulation of human gait"), model F0
#    per muscle; lumped groups are the sums given in each comment.
#  - Leg moment arms: magnitudes as reported for the Delp et al. 1990 (IEEE TBME 37(8)) lower-
#    limb model and by Arnold et al. 2010 (Ann Biomed Eng 38(2)); the angle dependence of the
#    knee extensors' moment arm (peak near 45 deg flexion) follows the shape in those models.
#  - Trunk: lumped bilateral groups; moment arms about L5/S1 of ~5.5 cm (erector spinae) and
#    ~8 cm (rectus abdominis) as in McGill & Norman 1986 (Spine 11(7)); forces are a project
#    estimate giving ~220 N m extensor and ~80 N m flexor capacity, not a literature F0.
sides: [r, l]
muscles:
  vastus_lateralis:
    bilateral: true
    max_isometric_force: 5149.0   # Rajagopal 2016 vaslat
    moment_arms:
      knee_flexion: [-0.040, -0.020, 0.013]  # 4.0 cm at 0, 4.8 cm at 45 deg, 3.9 cm at 90 deg
  vastus_medialis:
    bilateral: true
    max_isometric_force: 2748.0   # Rajagopal 2016 vasmed
    moment_arms:
      knee_flexion: [-0.040, -0.020, 0.013]
  vastus_intermedius:
    bilateral: true
    max_isometric_force: 1697.0   # Rajagopal 2016 vasint
    moment_arms:
      knee_flexion: [-0.040, -0.020, 0.013]
  rectus_femoris:
    bilateral: true
    max_isometric_force: 2192.0   # Rajagopal 2016 recfem
    moment_arms:
      hip_flexion: [0.040, 0.0, 0.0]         # Delp 1990: ~4 cm hip flexor
      knee_flexion: [-0.040, -0.020, 0.013]  # shares the patellar tendon with the vasti
  hamstrings:
    bilateral: true
    max_isometric_force: 5386.0   # Rajagopal 2016 bflh 2594 + semimem 2201 + semiten 591
    moment_arms:
      hip_flexion: [-0.065, 0.010, 0.0]      # Delp 1990 / Arnold 2010: ~6-7 cm extensor
      knee_flexion: [0.025, 0.010, 0.0]      # ~2.5 cm straight, ~4 cm at 90 deg
  gluteus_maximus:
    bilateral: true
    max_isometric_force: 3338.0   # Rajagopal 2016 glmax1 984 + glmax2 1406 + glmax3 948
    moment_arms:
      hip_flexion: [-0.065, 0.015, 0.0]      # extensor moment arm shrinks with flexion
  iliopsoas:
    bilateral: true
    max_isometric_force: 2448.0   # Rajagopal 2016 iliacus 1021 + psoas 1427
    moment_arms:
      hip_flexion: [0.035, 0.0, 0.0]         # Delp 1990: ~2-5 cm; mid value
  gastrocnemius:
    bilateral: true
    max_isometric_force: 4691.0   # Rajagopal 2016 gasmed 3116 + gaslat 1575
    moment_arms:
      knee_flexion: [0.020, 0.0, 0.0]
      ankle_dorsiflexion: [-0.050, 0.0, 0.0] # Achilles tendon ~5 cm
  soleus:
    bilateral: true
    max_isometric_force: 6195.0   # Rajagopal 2016 soleus
    moment_arms:
      ankle_dorsiflexion: [-0.050, 0.0, 0.0]
  tibialis_anterior:
    bilateral: true
    max_isometric_force: 1227.0   # Rajagopal 2016 tibant
    moment_arms:
      ankle_dorsiflexion: [0.040, 0.0, 0.0]
  erector_spinae:
    bilateral: false
    max_isometric_force: 4000.0   # project estimate, see SOURCES
    moment_arms:
      lumbar_flexion: [-0.055, 0.0, 0.0]
  rectus_abdominis:
    bilateral: false
    max_isometric_force: 1000.0   # project estimate, see SOURCES
    moment_arms:
      lumbar_flexion: [0.080, 0.0, 0.0]
