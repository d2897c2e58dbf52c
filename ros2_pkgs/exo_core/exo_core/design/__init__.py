"""Seed 001 section 4: the design study by optimal control (scenarios H, O, PO, DC).

planar.py    sagittal planar chain of the human (+ worn exo masses), symbolic in CasADi
symbolic.py  CasADi forms of the MTGs (eqs. 2-3), passive hip (6-8), beam (13-16), regression (22-23)
reference.py the reference lift on the planar chain (the lab's lift of a subject, or a recording's)
ocp.py       the optimal-control problem (eqs. 24-33) by direct collocation (trapezoidal or Hermite-Simpson), IPOPT
study.py     one subject's study: H + scenarios, Table 5 measures, interface summary
report.py    Table 5 / Table 6 rows beside seed 001's, plots, JSON
recording.py the optimal motion as a recording (CONTRACT.md)
"""
