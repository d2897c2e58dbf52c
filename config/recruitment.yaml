# Recruitment solver settings (exo_core.estimation.recruitment).
criterion: cubic          # seed 000 section 2.2: polynomial criterion of power 3
backend: fast             # structure-exploiting dual Newton; proxsuite | clarabel | osqp are references
residuals:
  # Weak residual actuators at the pelvis, signed (free variables with the criterion's penalty).
  force_strength: 5.0     # N, brief
  moment_strength: 2.0    # N m, brief
  # |f| <= bound_factor * strength keeps every back-end's box finite while leaving the residuals
  # effectively unbounded (50 kN, 20 kN m): normal frames stay feasible and report their use.
  bound_factor: 10000.0
dual_newton:
  tol_rel: 1.0e-10
  max_iterations: 100
sqp:
  tol: 1.0e-9
  max_iterations: 60
  floor_activation: 1.0e-4
