"""Seed 001 section 4: the design study by optimal control (scenarios H, O, PO, DC).

planar.py    sagittal planar chain of the human (+ worn exo masses), symbolic in CasADi
symbolic.py  CasADi forms of the MTGs (eqs. 2-3), passive hip (6-8), beam (13-16), regression (22-23)
reference.py the reference lift (the lab's lift motion of a subject) on the planar chain
ocp.py       the optimal-control problem (eqs. 24-33) by trapezoidal direct collocation, IPOPT
report.py    Table 5 / Table 6 rows beside seed 001's, plots, JSON
"""
