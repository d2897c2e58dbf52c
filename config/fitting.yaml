# Kinematic fitting (exo_core.fitting, exo_core.fit_session): seed 001 section 3.1.1 eq. (1)
#   min_q  sum_i a_i ||m_i^V(q) - m_i^C||^2 + sum_i b_i ||angle_axis(R_i^V(q)^T R_i^C)||^2
# solved per frame by Levenberg-Marquardt. The seed gives no values for a_i, b_i: ours are
# chosen on simulated lab recordings (1 mm noise, soft-tissue artefact), see the README.
fitting:
  weights:
    # a_i in 1/m^2, per segment, `default` for the rest.
    position: {default: 1.0}
    # b_i in 1/rad^2. 0.001: 1 deg of cluster rotation costs as much as 0.55 mm at one
    # marker. Chosen on simulated lab recordings (exo fit-report, chairless chair comfort,
    # 12 s): clusters there are small (2-9 cm sides) and the soft-tissue artefact moves each
    # marker its own way, so a cluster's measured orientation is noisy (1 mm over 2 cm is
    # ~3 deg) and deforms with hip/knee angle; max joint RMSE was 0.88 deg at b = 0,
    # 0.82 at 0.001, 1.06 at 0.003, 2.46 at 0.01. Larger b pays off for large rigid braces.
    orientation: {default: 0.001}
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

calibration:
  min_fraction_seen: 0.1       # of the calibration window's frames (a static average needs few)
  outlier_m: 0.01              # samples this far from a marker's median are ignored

refine:                        # the common marker offset the static trial cannot see
  enabled: true
  sample_every: 5
  max_samples: 30
  min_samples: 10
  min_excursion_rad: 0.8
  max_refinements: 4           # again at 2x, 4x, 8x the samples of the first

filters:
  sample_rate_hz: 100.0        # CONTRACT.md: /mocap/markers at 100 Hz
  offline_cutoff_hz: 5.0       # seed 001 section 2.1: bidirectional 2nd-order Butterworth, 5 Hz
  live_cutoff_hz: 6.0          # causal 2nd-order Butterworth (lag ~37 ms)
  order: 2
  max_gap_s: 0.1               # a longer gap restarts the live filter

min_markers: 6                 # fewer body markers in a frame: the frame is not fitted
