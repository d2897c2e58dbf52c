"""Ground truth beside a simulated recording: `<bag stem>.truth.npz`.

A recording never contains its truth (CONTRACT.md); the lab writes it next to the bag. The
file is an ordinary .npz (np.load reads it) written with fixed zip timestamps, so the same seed
gives the same bytes. Keys (SI units, world axes unless stated):

- `time` (T,) s after the first stamp: the marker acquisition instants, at which
  `joint_names`, `q`, `qd`, `qdd`, `tau` (net joint moments, CONTRACT.md signs), `root_q`
  (x y z qx qy qz qw of the pelvis), `phase`, pad poses, exo knee angles, the noise-free
  marker positions (`marker_positions`, float32, ~8 um steps) and `seat_force_<side>`, `seat_moment_<side>` (each pad on the thigh,
  world axes, about the pad-frame origin) are given;
- `plate_time` (P,) s: `feet_force`, `feet_moment`, `exo_force`, `exo_moment` (noise-free
  plate wrenches, about each plate's origin);
- `mat_time` (M,) s: `pressure_<side>` (M, 40, 20) Pa, the contact model's pressure at the
  cells (in 1 Pa steps);
- `effects`: JSON string of every effect's value and which are active; scalars describing the
  trial (`seed`, `body_mass`, `exo_mass`, ...).
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

_FIXED_DATE = (1980, 1, 1, 0, 0, 0)


class TruthError(ValueError):
    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"truth {key}: {problem}")
        self.key, self.problem = key, problem


@dataclass(frozen=True)
class Truth:
    arrays: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key in ("time", "joint_names", "q", "tau", "effects"):
            if key not in self.arrays:
                raise TruthError(key, "missing")

    def save(self, path: str | Path) -> Path:
        """Write the .npz deterministically (sorted keys, fixed timestamps, deflate)."""
        path = Path(path)
        with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for key in sorted(self.arrays):
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, np.asarray(self.arrays[key]), allow_pickle=False)
                info = zipfile.ZipInfo(f"{key}.npy", date_time=_FIXED_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                archive.writestr(info, buffer.getvalue())
        return path


def truth_path(bag: str | Path) -> Path:
    """`<dir>/<stem>.truth.npz` beside `<dir>/<stem>.mcap`."""
    bag = Path(bag)
    return bag.with_name(f"{bag.stem}.truth.npz")
