"""The exoskeleton a recording declares: the `design` block of its `/recording/info`.

A lift recording of the prototype has no such block. An optimal motion of seed 001's design
study (`exo design`, scenarios PO and DC) was computed with other passive parameters (Table 6:
the passive hip's P, B, C, R and the beams' radius r) and, in DC, with hip motors and 3 kg more
on the pelvis module; to replay it through the live lift graph the estimator must model that
device, so the recording says which it is:

```yaml
design:
  scenario: PO                      # the design study's scenario (O, PO, DC)
  parameters: {pretension: 0.178, lever_arm: 0.0196, roller_distance: 0.0263,
               profile_radius: 0.0058, beam_radius: 0.00247}   # SI, P as a fraction
  added_pelvis_mass: 0.0            # kg on the pelvis module (a point) ...
  added_mass_at: [x, y, z]          # ... here, m in the human pelvis segment's frame
                                    #     (absent: the pelvis segment's COM)
  hip_motor:                        # DC only: the hip motors' torque (both sides, N m, + flexing
    stamps_ns: [...]                # the thigh bar) at these stamps, linear between them, held
                                    # at the first / last value before / after them
    torque: [...]
```

The motors are torque-controlled (seed 001 eq. 28): their torque is the device's own input, a
schedule the optimisation computed, not something the estimator infers, so the recording
carries it as the schedule the controller would play. (A measured motor torque, e.g. the
`effort` of the passive-hip joints on `/exo/joint_states`, would be the hardware's equivalent;
the suite's recording writer has no effort column.)

CONTRACT.md lists the keys of `/recording/info` without excluding others, and every reader in
the suite ignores keys it does not know (exo_msgs_py.mcap_io and validate check `format`
only), so a recording with the block stays a valid recording for every other consumer.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from exo_core.devices.beam import BeamParameters
from exo_core.devices.passive_hip import PassiveHipParameters

HIP_KEYS = ("pretension", "lever_arm", "roller_distance", "profile_radius")
BEAM_KEYS = ("beam_radius",)
PARAMETERS = HIP_KEYS + BEAM_KEYS


class DesignBlockError(ValueError):
    """A `design` block the estimator cannot model (unknown or missing keys, bad numbers)."""


@dataclass(frozen=True)
class RecordedDesign:
    scenario: str = "O"
    parameters: dict[str, float] = field(default_factory=dict)  # PARAMETERS, SI
    added_pelvis_mass: float = 0.0  # kg
    added_mass_at: tuple[float, float, float] | None = None  # m, pelvis segment frame (None: its COM)
    motor_stamps_ns: tuple[int, ...] = ()  # hip motor schedule (empty: no motors)
    motor_torque: tuple[float, ...] = ()  # N m, both sides, + flexing the thigh bar

    def to_info(self) -> dict[str, Any]:
        out = {"scenario": self.scenario, "parameters": {k: float(v) for k, v in self.parameters.items()},
               "added_pelvis_mass": float(self.added_pelvis_mass)}
        if self.added_mass_at is not None:
            out["added_mass_at"] = [float(v) for v in self.added_mass_at]
        if self.motor_stamps_ns:
            out["hip_motor"] = {"stamps_ns": [int(t) for t in self.motor_stamps_ns],
                                "torque": [float(v) for v in self.motor_torque]}
        return out

    def hip_motor_at(self, stamp_ns: int) -> float:
        """The motors' torque at a stamp (N m): linear between the schedule's points, held
        outside them (0 without motors)."""
        if not self.motor_stamps_ns:
            return 0.0
        t = np.asarray(self.motor_stamps_ns, dtype=np.int64)
        return float(np.interp(float(stamp_ns - t[0]), (t - t[0]).astype(float), self.motor_torque))

    @staticmethod
    def from_info(info: Mapping[str, Any] | None) -> "RecordedDesign | None":
        """The block of a parsed `/recording/info` (None when there is none: the prototype)."""
        block = (info or {}).get("design")
        if block is None:
            return None
        if not isinstance(block, Mapping):
            raise DesignBlockError("/recording/info design: not a mapping")
        unknown = set(block) - {"scenario", "parameters", "added_pelvis_mass", "added_mass_at", "hip_motor"}
        params = block.get("parameters") or {}
        unknown |= {f"parameters.{k}" for k in set(params) - set(PARAMETERS)}
        if unknown:
            raise DesignBlockError(f"/recording/info design: unknown keys {sorted(unknown)}")
        motor = block.get("hip_motor") or {}
        try:
            values = {k: float(v) for k, v in params.items()}
            mass = float(block.get("added_pelvis_mass", 0.0))
            stamps = tuple(int(t) for t in motor.get("stamps_ns", ()))
            torque = tuple(float(v) for v in motor.get("torque", ()))
            at = block.get("added_mass_at")
            at = None if at is None else tuple(float(v) for v in at)
        except (TypeError, ValueError, AttributeError) as exc:
            raise DesignBlockError(f"/recording/info design: {exc}") from exc
        if any(not v > 0.0 for k, v in values.items() if k != "pretension") or not mass >= 0.0:
            raise DesignBlockError("/recording/info design: lengths must be > 0 and the added mass >= 0")
        if len(stamps) != len(torque) or any(b <= a for a, b in zip(stamps, stamps[1:])) \
                or not np.all(np.isfinite(torque)):
            raise DesignBlockError("/recording/info design.hip_motor: one finite torque per increasing stamp")
        if at is not None and (len(at) != 3 or not np.all(np.isfinite(at))):
            raise DesignBlockError("/recording/info design.added_mass_at: three finite coordinates (m)")
        return RecordedDesign(str(block.get("scenario", "O")), values, mass, at, stamps, torque)

    def hip(self, base: PassiveHipParameters) -> PassiveHipParameters:
        return base.with_(**{k: self.parameters[k] for k in HIP_KEYS if k in self.parameters})

    def beam(self, base: BeamParameters) -> BeamParameters:
        return replace(base, radius=self.parameters["beam_radius"]) if "beam_radius" in self.parameters else base


__all__ = ["BEAM_KEYS", "DesignBlockError", "HIP_KEYS", "PARAMETERS", "RecordedDesign"]
