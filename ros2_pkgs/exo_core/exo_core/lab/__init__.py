"""The simulated lab: recordings with known truth, made from physics the estimator never sees.

Never imports rclpy, exo_msgs_py or the estimator (fitting, recruitment, contact muscles).
Entry point: `scenarios.simulate(ScenarioRequest)` -> `LabRecording(streams, truth)`.

- scenarios.py: the scenario and demo tables; request.py: their request and result types, which
  chair_session.py / lift_session.py import (they define the simulators and demos).
- chair.py: the chairless-chair trial (seed 000); chair_legs.py: the legs' motion;
  soft_contact.py: soft thigh on the curved pad; posture.py: sagittal postures and (q, v, a);
  equilibrium.py: momentum rates, plate wrenches, inverse dynamics; timeline.py: phases, sway.
- sensors.py: instrument realism; marker_layout.py: where the clusters sit; effects.py: the
  hidden effects; recording.py: the plain streams; truth.py: the truth file; settings.py:
  config/lab.yaml, typed.
"""
