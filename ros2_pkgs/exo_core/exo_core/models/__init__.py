"""Pinocchio model builders: the human (human.py), the chairless chair (chair.py), the spinal
exoskeleton (spinal.py), the shared tree description and URDF writer (urdf.py) and the device
numbers from config/devices.yaml (device_params.py). Import the submodules directly."""
