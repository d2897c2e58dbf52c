"""`exo diagnose`: where model and recording differ, which physics was left out, and the fit
once it is modelled (issue 11).

- channels.py: the recorded channels beyond what the estimator reads (both plates' wrenches,
  exo encoders) and the consistency relations between channels (model against recording);
- noise.py: noise per channel from the data (calibration trial, quiet phases);
- candidates.py: the library of candidate effects, each its own physics and physical unit;
- select.py: blocked cross-validation over time, complexity penalty, practical floors;
- overlay.py: the chosen effect as a config overlay the offline path and the estimator load;
- report.py: JSON (issue 11 item 5) and the HTML report.
"""
