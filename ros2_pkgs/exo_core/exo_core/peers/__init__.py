"""Independent peers (OpenSim) used by tests to check the suite's kinematics and dynamics."""
