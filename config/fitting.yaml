# Kinematic fitting (exo_core.kinematics.fitting, exo_core.kinematics.fit_session): seed 001 section 3.1.1 eq. (1)
#   min_q  sum_i a_i ||m_i^V(q) - m_i^C||^2 + sum_i b_i ||angle_axis(R_i^V(q)^T R_i^C)||^2
# solved per frame by Levenberg-Marquardt. The seed gives no values for a_i, b_i: ours are
# chosen on simulated lab recordings (1 mm noise, soft-tissue artefact), see the README.
fitting:
  weights:
    # a_i in 1/m^2, per segment, `default` for the rest. Thigh and shank braces ride on soft
    # tissue (config/lab.yaml: they translate and turn on the bone by mm and degrees with hip
    # and knee flexion, as bone-pin studies report, Andersen 2012, Benoit 2006), so their
    # markers count less: the leg chain between the pelvis and the foot, whose braces sit on
    # bony landmarks (Leardini 2005), then carries more of the thigh and shank angles. Their
    # artefact is a bias the 5 Hz filter keeps, the chain's extra noise it mostly removes.
    # The pelvis and trunk braces sit on bony landmarks and carry no artefact either: their
    # positions count more than the default (which also covers feet, head and arms), so the
    # thigh braces' artefact tilts the pelvis less through the hip (it had biased the lab's
    # seated lumbar angle by ~0.7 deg). Measured with everything else as below (worst joint RMSE
    # per trial, mean / max / within 1.0 deg) on the 81 trials named below: pelvis, trunk_mid,
    # trunk_upper 1, 1, 1: 0.754 / 1.034 / 80; 2, 1, 1: 0.744 / 1.030 / 80; 4, 1, 1: 0.737 /
    # 1.025 / 79; 3, 2, 2: 0.711 / 0.944 / 81; 4, 3, 3 (this setting): 0.694 / 0.923 / 81; and
    # on 19 trials not used before (chair seeds 23-27 x 3 seats, lifts of S2-S5 seeds 21-24):
    # 1, 1, 1: 0.725 / 0.821 / 19; 3, 2, 2: 0.689 / 0.782 / 19; 4, 3, 3: 0.675 / 0.772 / 19.
    # The pelvis position, though, is now 0.2 like the other skin braces' (issue 10 item 8): the
    # pelvis brace rides on the skin over the sacrum, which moves on the bone as the hips flex
    # (Fiorentino et al. 2017, Gait Posture 55:184, dual fluoroscopy: pelvis skin markers move
    # 0.3-5.4 cm), a motion the project's lab does not simulate, so the 4 above was that lab's
    # artefact model. The pelvis (the model's root) is then placed by the chain: the trunk braces
    # through the lumbar joint and both legs down to the feet on the floor; its orientation term
    # (0.04 below) stays. Measured with `python tests/fitting_bias.py` (median fitted - true joint
    # angle over quiet sitting, worst joint of each 9 s trial): on lab variants whose pelvis brace
    # slides with the hips (exo_core.lab.variants), pelvis 4 / 0.2: pelvis_slide low 5 S1 3.24 /
    # 0.86 (the setting chosen here), comfort 31 S2 2.95 / 0.46, high 32 S3 2.66 / 0.52, low 51 S3
    # 3.01 / 0.65, high 52 C1 2.47 / 0.70; skin_lag_pelvis low 33 S5 3.42 / 1.00, comfort 53 S1
    # 3.72 / 0.86, high 54 S2 2.86 / 0.60; pelvis_slide comfort 56 S5 3.10 / 0.76; skin_lag comfort
    # 55 S4 0.67 / 0.79. On the project's lab (no pelvis slide) 4 / 0.2: low 5 S1 0.64 / 0.68, comfort 21 S4 0.56 / 0.71, high 23 S5
    # 0.58 / 0.48, low 41 S1 1.03 / 1.10 (hip adduction), comfort 42 S3 0.47 / 0.61, high 43 C1
    # 0.44 / 0.46, comfort 44 S5 0.89 / 0.96, low 45 S2 0.51 / 0.49, high 46 S4 0.40 / 0.51;
    # `exo fit-report` worst joint RMSE on bags/lift_stoop_exo 0.69 / 0.79, lift_stoop_no_exo
    # 0.72 / 0.78, chair_low 0.73 / 0.81, chair_comfort 0.66 / 0.79, chair_high 0.68 / 0.76: a few tenths of a degree lost where the pelvis brace does not slide, 2-3 deg
    # gained where it does.
    position: {default: 1.0, pelvis: 0.2, trunk_mid: 3.0, trunk_upper: 3.0,
               r_thigh: 0.2, l_thigh: 0.2, r_shank: 0.2, l_shank: 0.2}
    # b_i in 1/rad^2 (b/a = 0.01: 1 deg of cluster rotation costs as much as 1.7 mm at one
    # marker). A brace's orientation is immune to its translation on the skin; on the pelvis
    # and feet it also carries no artefact, so it counts more, the more so on the feet (their
    # orientation sets the ankle, and the hip rotation about the hip-ankle line). On the pelvis
    # a larger weight passes the cluster's own noise (1 mm on a ~3 cm triangle, ~2 deg a frame)
    # into the hip and lumbar angles, a smaller one lets the pelvis tilt with the thigh braces.
    # The thigh brace's main artefact is a turn about the medial-lateral axis (Barre 2017), which
    # its orientation would pass into hip flexion: it counts least.
    # Measured (exo fit-report on 45 lab trials: chair seeds 0-12 x 3 seats, 6 lifts; worst
    # joint RMSE per trial, mean / max / trials within 1.0 deg; gap fill on, its end offsets
    # from one frame in the first three rows, from 10 / 25 frames in the others):
    #   pelvis, feet 0.1, default 0.005, positions all 1 (the previous setting): 0.97 / 1.25 / 34
    #   pelvis 0.03, feet 0.3, default 0.01:                                      0.87 / 1.39 / 39
    #   pelvis 0.01, feet 0.1:                                                    1.06 / 2.20 / 20
    #   pelvis 0.04, feet 0.3, default 0.01, thigh/shank positions 0.5:           0.76 / 1.06 / 43
    #   ... and thigh orientation 0.003:                                          0.74 / 1.02 / 44
    #   ... pelvis 0.05 instead:                                                  0.75 / 1.05 / 42
    #   ... with the filter's edge padding (exo_core.kinematics.filters):                    0.74 / 1.00 / 45
    # Then on those 45 and 36 more (chair seeds 13-22 x 3 seats, lifts free/stoop/squat of S1-S5,
    # seeds 11-16), thigh/shank position weights 0.5: 0.76 / 1.23 / 77 of 81; 0.3 and 0.5
    # (shank/thigh either way): 77; 0.3: 0.75 / 1.08 / 78; 0.2 (this setting): 0.75 / 1.07 / 79.
    orientation: {default: 0.01, pelvis: 0.04, r_foot: 0.3, l_foot: 0.3, r_thigh: 0.003, l_thigh: 0.003}
  solver:
    max_iterations: 3          # trials per warm-started frame, rejected LM steps included
    accepted_steps: 1          # ... which stops after one accepted Gauss-Newton step from the
                               # constant-velocity prediction: the next step is ~3 % of it
                               # (measured); on the lab, joint RMSE 0.770 deg vs 0.771 with 2
    cold_max_iterations: 60    # first frame after calibration
    lambda_initial: 1.0e-4     # LM damping relative to diag(J^T J)
    lambda_up: 10.0
    lambda_down: 0.3
    regularisation: 1.0e-8     # absolute damping: DoFs without markers stay where they were
    step_tolerance: 5.0e-4     # rad or m: converged when every coordinate moved less
    cost_tolerance: 1.0e-6     # converged when the cost fell by less than this fraction
  swap:
    min_error_m: 0.015         # a fully seen cluster this far off its prediction is checked
    improvement: 0.2           # relabelling must cut the cluster's cost below this fraction
    # After the fit, a marker farther than this from the model is left out and the frame refitted
    # without it, the worst first, at most max_outliers a frame; reported per label (a label from
    # another cluster, a ghost). The lab's largest honest residuals are ~1 cm (1 mm noise, thigh
    # and shank braces up to ~8 mm off their bone).
    outlier_m: 0.03
    max_outliers: 4

calibration:
  min_fraction_seen: 0.1       # of the calibration window's frames (a static average needs few)
  outlier_m: 0.01              # samples this far from a marker's median are ignored

refine:                        # the common marker offset the static trial cannot see
  enabled: true
  sample_every: 5
  max_samples: 30
  min_samples: 10
  min_excursion_rad: 0.8
  # ... or the first refinement as soon as its samples determine the offset: the refined layout
  # is then sure to be nearer the truth than the static one for residuals of any correlation
  # (fitting.observed_directions, a Cauchy-Schwarz bound, no length or count to choose). Clean
  # markers pass at the first frames that turn a segment; on the lab's soft-tissue braces the
  # bound stays above the offset until the excursion rule fires (docs/design.md, replay section).
  when_observed: true
  max_refinements: 4           # again at 2x, 4x, 8x the samples of the first

filters:
  sample_rate_hz: 100.0        # CONTRACT.md: /mocap/markers at 100 Hz
  offline_cutoff_hz: 5.0       # seed 001 section 2.1: bidirectional 2nd-order Butterworth, 5 Hz
  live_cutoff_hz: 6.0          # causal 2nd-order Butterworth (lag ~37 ms)
  order: 2
  max_gap_s: 0.1               # a longer gap restarts the live filters
  # Live positions (filters.LivePositions): each frame's fit tracked by an alpha-beta filter,
  # alpha this, beta = alpha^2/(2 - alpha); 1 publishes each frame's own fit. Measured on 17
  # lab trials (bundled chair_low, chair_high, lift_stoop_no_exo; 12 lifts of S1-S5; chair
  # seeds 3 and 14; worst live joint RMSE per trial, mean / max): per-frame fits 2.44 / 2.90
  # deg, a causal 2nd-order Butterworth at 6 / 10 Hz 1.76 / 2.98 and 1.45 / 2.63 (it lags a
  # moving joint), alpha 0.16: 1.13 / 2.67, 0.2: 1.18 / 2.54, 0.25: 1.26 / 2.47, 0.3: 1.36 /
  # 2.44. The max is a fast reach for the box (S1 stoop, seed 1: shoulder, 2.4 in the fits
  # themselves). A smaller alpha follows a joint that speeds up worse (error ~ acceleration x
  # dt^2 / beta): on the synthetic trial of tests/test_fitting_core.py (0.7 Hz arm sway) the
  # worst joint is 1.20 deg in the fits, 1.53 at alpha 0.16, 1.22 at 0.25. Our choice: 0.25.
  live_position_gain: 0.25

# Offline (exo fit-report, replay): a marker's gap of at most max_gap_s, with a marker of its
# cluster seen throughout, is filled from its offset to that marker, read off a smoothing
# spline through the offsets of 0.6 s each side of the gap (exo_core.kinematics.gap_fill, "pattern
# fill"). Measured on lab chair trials (exo fit-report, worst joint RMSE; lab occlusions
# 0.05/s per marker, mean 0.3 s; braces as drawn before they were made triangles,
# config/lab.yaml): seed 10 low 2.07 -> 0.85 deg, seed 8 1.19 -> 0.94, seed 11 1.31 -> 0.99.
# The spline in place of a line between the gap's ends, on the 81 lab trials named above
# (worst joint RMSE per trial, mean / max / within 1.0 deg): 0.762 / 1.204 / 78 -> 0.754 /
# 1.034 / 80 (the stoop-5 and free-16 lifts, whose pelvis markers hid while it turned).
# Live fitting does not fill (the gap's end is not known yet).
gap_fill:
  enabled: true
  max_gap_s: 1.0

min_markers: 6                 # fewer body markers in a frame: the frame is not fitted
# The live chain starts cold from the static pose this many frames before the first live frame
# (exo_core.kinematics.fit_session.prime_frames): what is left at that frame of the difference
# from one chain through the static trial, which the live filters' slowest pole (the alpha-beta
# tracker's, radius sqrt(1 - 0.25) a frame) takes down: 1e-3 -> 49 frames, 0.49 s at 100 Hz.
prime_residual: 1.0e-3

# Segment scaling from the static trial (exo_core.kinematics.scaling), as OpenSim's scale tool does it:
# each measurement is a distance the static trial determines, compared with the same distance
# on the de Leva model with the clusters at their nominal places (config/marker_protocol.yaml);
# one scale factor per group of segments, by weighted least squares over all measurements.
# Off by default: `exo fit-report --scale` (or enabled: true) switches it on for fit-report.
# The live graph always fits the unscaled model (kinematic_fitter warns when enabled): its
# interface_estimator builds its model from /recording/info alone, and both must be one model.
scaling:
  enabled: false
  # factor -> segments it scales. Chosen for what the lab's clusters can resolve (+-4 cm brace
  # placement, centroid sd 1.3 cm, config/marker_protocol.yaml): thigh and shank each span
  # < 0.3 m between cluster centres, so separate factors would carry ~4-5 % standard errors;
  # together (both sides) 0.9 %. The trunk (de Leva LPT + MPT + UPT) 1.9 %. Not scaled (see
  # exo_core.kinematics.scaling): head, feet, arms.
  groups:
    legs: [r_thigh, r_shank, l_thigh, l_shank]
    trunk: [pelvis, trunk_mid, trunk_upper]
  # [a, b]: the distance between the centroids of clusters a and b in the static trial;
  # `floor` as a: the centroid's height above the floor (world z = 0 is the floor, and in the
  # static trial the soles are on it, CONTRACT.md). Heights are used because every joint is
  # at 0 in the static trial (the segments stand vertically, so a centroid's height spans every
  # segment below it) and each involves one centroid's placement error, not two.
  # The head and upper-arm heights span the whole trunk; they assume the head, the upper arms
  # and the shoulder drop at their de Leva / stature-scaled values (not scaled). Measured on
  # simulated S4 (trunk x 1.08, legs x 0.944) chair trials, seeds 1, 2, 3, 7, the trunk factor
  # was off the truth by 0.7, 1.0, 0.1, 0.2 % with them and 3.5, 3.1, 2.1, 0.1 % without (the
  # 7 shank/thigh/pelvis/trunk heights only); on the seed-7 stoop lift 3.0 % vs 6.7 % (its
  # pelvis and trunk_upper braces sit 2.5 and 2.1 cm off their nominal heights). The standard
  # error falls from 3.2 % to 1.9 %.
  measurements:
    - [floor, r_shank]
    - [floor, l_shank]
    - [floor, r_thigh]
    - [floor, l_thigh]
    - [floor, pelvis]
    - [floor, trunk_mid]
    - [floor, trunk_upper]
    - [floor, head]
    - [floor, r_upper_arm]
    - [floor, l_upper_arm]
  # A factor whose standard error (from the protocol's centroid tolerance) exceeds this is
  # not applied (left at 1, and the report says why): it would add more error than it removes
  # for a subject within a few % of de Leva's proportions. Our choice.
  max_standard_error: 0.04
