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
  # Ground-reaction contact muscles under each sole (seed 000 ref. [8], AnyBody GRF prediction),
  # as the live estimator has them. Node grid and strength are a project choice (no literature
  # value used): a 5 x 3 grid over a 0.24 m x 0.09 m sole, normal strength per node 0.1 x body
  # weight (chosen before the chair was a mechanism, when the feet set the support).
  rows: 5
  cols: 3
  length: 0.24
  width: 0.09
  node_strength_body_weight: 0.1
seed000_feet:
  # The feet of seed 000's model, used by `exo sweep` (exo_core.studies.sweep), which reproduces
  # that paper. Seed 000 (section 2.2) predicts the feet's reaction with AnyBody's GRF prediction
  # (its ref. [8]; the AnyBody Managed Model Repository docs cite Fluit et al. 2014, J Biomech
  # 47(10) 2321-2329). The AnyBody class template's defaults (github.com/AnyBody/GRF-prediction,
  # GRFPrediction/FootPlateConditionalContact.any and GRF_example.any): 25 contact nodes per foot
  # (CreateFootContactNodes25), five actuators per node (normal, n +- mu t), each of strength
  # 200 N (Settings.Strength), friction 0.5 (the friction_coefficient above). The 5 x 5 grid over
  # the sole is ours (AnyBody places its nodes on the foot's outline). Why it matters: the cubic
  # cost of a sole goes as 1 / (nodes^2 S^3), and `feet` above costs ~50 x these; with them any
  # shear or CoP shift at the feet cost more than the muscles it spared, the seat's CoP stayed
  # forward at high S0 and seed 000 Figs. 2 and 4 were not reproduced (docs/chair.md).
  rows: 5
  cols: 5
  length: 0.24
  width: 0.09
  node_strength_n: 200.0
