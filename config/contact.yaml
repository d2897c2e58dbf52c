# Contact muscles (exo_core.estimation.contact): the VFPs of the seat pads and the feet.
friction_coefficient: 0.5        # brief's default; edges of the pyramid are n + mu t
seat:
  # Seed 000 eq. (1): S_ij = S0 [c1 + (i - 1)(c2 - c1)/39] for a cell with P_ij > 0, else inactive.
  # c1 = 0.8, c2 = 1.2 gave the CoP closest to the measured one (seed 000 section 3.2).
  # S0: seed 000 studied 5..150 N and found an optimum zone near the vertex of its Fig. 3 curve
  # without stating one number; 10 N is a value inside the studied range, to be set by sweep.py.
  s0: 10.0
  c1: 0.8
  c2: 1.2
feet:
  # Ground-reaction contact muscles under each sole (seed 000 ref. [8], AnyBody GRF prediction).
  # Node grid and strength are a project choice (no literature value used): a 5 x 3 grid over a
  # 0.24 m x 0.09 m sole, normal strength per node 0.1 x body weight (the feet then take ~10-15 %
  # of the weight in the synthetic seated frames; the sweep tests are calibrated on this value).
  rows: 5
  cols: 3
  length: 0.24
  width: 0.09
  node_strength_body_weight: 0.1
