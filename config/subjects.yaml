# Built-in subjects of the two seed studies.
#
# C1: seed 000 (chairless chair), section 2: "a male subject (163.0 cm and 73.8 kg)".
# S1..S5: seed 001 (spinal exoskeleton), section 2.1 gives only ranges for its five male
#   subjects: "weight 60-82 kg; height 1.70-1.82 m". The individual values below are CHOSEN
#   within those ranges (distinct, spanning both ends); they are not the paper's data.
#   Section 5 says subject 4's "upper body is also significantly longer than that of the other
#   subjects": S4 gets trunk_length_factor 1.08 (LPT, MPT, UPT lengths x 1.08, thigh and shank
#   shortened so that the stature is unchanged; a modelling choice, the paper gives no number).
subjects:
  C1: {mass: 73.8, height: 1.63, sex: male}
  S1: {mass: 72.0, height: 1.76, sex: male}
  S2: {mass: 60.0, height: 1.70, sex: male}
  S3: {mass: 82.0, height: 1.82, sex: male}
  S4: {mass: 77.0, height: 1.79, sex: male, trunk_length_factor: 1.08}
  S5: {mass: 66.0, height: 1.73, sex: male}
