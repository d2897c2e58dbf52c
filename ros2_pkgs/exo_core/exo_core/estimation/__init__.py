"""Estimation: inverse dynamics, muscles and torque generators, contact muscles, the recruitment QP, the per-frame estimator, frame pairing."""
