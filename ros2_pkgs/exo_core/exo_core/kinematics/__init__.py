"""Kinematics: marker calibration, segment scaling, the eq. (1) fit of seed 001, filters, gap fill, device plate poses."""
