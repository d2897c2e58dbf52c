"""Soft thigh tissue pressed into the curved seat pad: the lab's source of interface pressure.

The posterior thigh is a slightly conical cylinder (radius tapering from the hip toward the
knee) whose axis runs along the thigh. Pressed into the trough of the pad, its undeformed
surface would overlap the pad surface; the overlap at each mat cell, measured radially from
the thigh axis, is the local tissue deformation delta. A nonlinear (stiffening) Winkler
foundation turns deformation into pressure:

    p(delta) = E0 / alpha * (exp(alpha * delta / h) - 1)

(E0 small-strain modulus, h tissue thickness over the femur, alpha the stiffening), so the
contact area is exactly where the tissue deforms. The depth to which the thigh sinks into the
pad is whatever makes the pad-normal force equal the load the posture's equilibrium puts on
the seat; it is found by a vectorised safeguarded Newton iteration over all frames at once.

Friction: the pad holds a shear traction proportional to the local pressure (uniform use of
friction over the contact), capped at mu times the pressure; what the seat cannot hold is
reported so that the scenario can hand it to the feet (slip).

All arrays are in the pad frame of CONTRACT.md; cells are the 800 mat cells of
`exo_core.devices.seat_pad.pad_grid`, in row-major image order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_core.devices.seat_pad import CELL_AREA_M2, MAT_COLS, MAT_ROWS, PadGrid


class ContactSolveError(RuntimeError):
    """The sinking depth for a requested seat load could not be found."""

    def __init__(self, frame: int, target_n: float, reached_n: float) -> None:
        super().__init__(
            f"frame {frame}: seat normal force {target_n:.1f} N not reached (got {reached_n:.1f} N)"
        )
        self.frame, self.target_n, self.reached_n = frame, target_n, reached_n


@dataclass(frozen=True)
class TissueLaw:
    """Stiffening Winkler foundation of the posterior thigh (values in config/lab.yaml)."""

    modulus_pa: float  # E0, small-strain compressive modulus
    thickness_m: float  # h, soft tissue between skin and femur
    stiffening: float  # alpha, dimensionless

    def pressure(self, delta: np.ndarray) -> np.ndarray:
        """Pressure (Pa) for a deformation delta (m); zero where there is no overlap."""
        strain = np.maximum(delta, 0.0) / self.thickness_m
        return self.modulus_pa / self.stiffening * np.expm1(self.stiffening * strain)

    def slope(self, delta: np.ndarray) -> np.ndarray:
        """dp/d(delta) (Pa/m), zero outside the contact."""
        strain = np.maximum(delta, 0.0) / self.thickness_m
        return np.where(delta > 0.0, self.modulus_pa / self.thickness_m * np.exp(self.stiffening * strain), 0.0)

    def softened(self, compliance: float) -> "TissueLaw":
        """The same tissue `compliance` times as compliant (the compliance effect)."""
        return TissueLaw(self.modulus_pa / compliance, self.thickness_m, self.stiffening)


@dataclass(frozen=True)
class ThighSurface:
    """Undeformed posterior thigh as a cone about the thigh axis (radius linear in the distance
    from the hip along the axis)."""

    radius_at_hip_m: float
    radius_at_knee_m: float
    length_m: float

    def radius(self, xi: np.ndarray) -> np.ndarray:
        frac = np.clip(xi / self.length_m, 0.0, 1.0)
        return self.radius_at_hip_m + (self.radius_at_knee_m - self.radius_at_hip_m) * frac


@dataclass(frozen=True)
class ThighAxis:
    """The thigh's axis in one pad's frame, per frame: a point at the hip end and the unit
    direction hip -> knee, both (F, 3). `touch_depth` is not part of it: see `sink`."""

    origin: np.ndarray
    direction: np.ndarray

    def sink(self, depth: np.ndarray) -> "ThighAxis":
        """The axis moved `depth` (F,) metres into the pad (along the pad's -z)."""
        shift = np.zeros_like(self.origin)
        shift[:, 2] = -np.asarray(depth, float)
        return ThighAxis(self.origin + shift, self.direction)


@dataclass(frozen=True)
class ContactField:
    """Per-frame contact on one pad: pressure (F, 40, 20) Pa, the friction use (F,) (shear
    traction / pressure, toward pad +x), the resultant force of the pad on the thigh and its
    moment about the pad-frame origin (F, 3) each, in pad axes, and the shear the posture
    asked for but the friction could not hold (F,) N along pad +x."""

    pressure: np.ndarray
    friction_use: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    unheld_shear: np.ndarray

    @property
    def normal_force(self) -> np.ndarray:
        return self.force[:, 2]


def deformation(grid: PadGrid, axis: ThighAxis, surface: ThighSurface) -> np.ndarray:
    """Radial overlap (F, 800) of the undeformed thigh with each cell centre (m, >0 in contact)."""
    centres = grid.flat()[0]  # (800, 3)
    # |c - o|^2 - ((c - o).u)^2 by matrix products: no (F, 800, 3) temporaries.
    xi = centres @ axis.direction.T - np.sum(axis.origin * axis.direction, axis=1)  # (800, F)
    dist2 = (np.sum(centres**2, axis=1)[:, None] - 2.0 * centres @ axis.origin.T
             + np.sum(axis.origin**2, axis=1)[None, :] - xi**2)
    return (surface.radius(xi) - np.sqrt(np.maximum(dist2, 0.0))).T


def _normal_force(grid: PadGrid, delta: np.ndarray, law: TissueLaw) -> tuple[np.ndarray, np.ndarray]:
    """Pad-normal force (F,) and its derivative w.r.t. sinking depth (F,)."""
    nz = grid.flat()[1][:, 2]
    force = CELL_AREA_M2 * law.pressure(delta) @ nz
    # Sinking the axis by dd along -z raises the radial overlap by about nz * dd (the radial
    # direction at a contact cell is close to the cell normal).
    slope = CELL_AREA_M2 * law.slope(delta) @ (nz * nz)
    return force, slope


def solve_sinking(grid: PadGrid, axis: ThighAxis, surface: ThighSurface, law: TissueLaw,
                  normal_target: np.ndarray, tol_n: float = 1e-9, max_iter: int = 80) -> np.ndarray:
    """Depth (F,) the thigh axis must sink into the pad for the pad-normal force to equal
    `normal_target` (F,) N. Frames with a target <= 0 get the depth at which contact begins."""
    target = np.asarray(normal_target, float)
    delta0 = deformation(grid, axis, surface)
    nz = grid.flat()[1][:, 2]
    # Bracket: no overlap anywhere (lo) ... deep enough (hi), then Newton inside the bracket.
    lo = -np.max(delta0 / nz, axis=1)
    hi = lo + 3.0 * law.thickness_m
    depth = lo + 0.3 * law.thickness_m
    positive = target > 0.0
    active = positive.copy()  # unloaded frames need no iteration: they get the touching depth
    for _ in range(max_iter):
        if not np.any(active):
            break
        delta = delta0[active] + depth[active, None] * nz[None, :]
        force, slope = _normal_force(grid, delta, law)
        err = force - target[active]
        done = np.abs(err) <= tol_n * np.maximum(1.0, target[active])
        d, l, h = depth[active], lo[active], hi[active]
        l = np.where(err < 0.0, d, l)
        h = np.where(err >= 0.0, d, h)
        newton = d - err / np.maximum(slope, 1e-12)
        step = np.where((newton > l) & (newton < h), newton, 0.5 * (l + h))
        depth[active] = np.where(done, d, step)  # a converged frame keeps its depth
        lo[active], hi[active] = l, h
        active[np.flatnonzero(active)[done]] = False
    reached = _normal_force(grid, delta0 + depth[:, None] * nz[None, :], law)[0]
    bad = positive & (np.abs(reached - target) > 1e-6 * np.maximum(1.0, target))
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ContactSolveError(k, float(target[k]), float(reached[k]))
    lo_touch = -np.max(delta0 / nz, axis=1)
    return np.where(positive, depth, lo_touch)


def contact_field(grid: PadGrid, axis: ThighAxis, depth: np.ndarray, surface: ThighSurface,
                  law: TissueLaw, shear_wanted: np.ndarray, mu: float) -> ContactField:
    """Pressure and resultant wrench of the pad on the thigh with the axis sunk by `depth`.

    `shear_wanted` (F,) is the shear (N, along pad +x) the posture's equilibrium asks of the
    pad; the pad holds at most mu times the total normal contact force (Coulomb, uniform use).
    The deformation is taken along the pad normal, as `solve_sinking` does, so the force here
    is exactly the one the depth was solved for.
    """
    nz = grid.flat()[1][:, 2]
    delta = deformation(grid, axis, surface) + np.asarray(depth, float)[:, None] * nz[None, :]
    pressure = law.pressure(delta)  # (F, 800)
    total = CELL_AREA_M2 * pressure.sum(axis=1)
    held = np.clip(shear_wanted, -mu * total, mu * total)
    use = np.divide(held, total, out=np.zeros_like(total), where=total > 0.0)
    centres, normals, along, _ = grid.flat()
    # Cell force A p (n + use t); sums over cells as matrix products with the per-cell
    # directions and their moments c x n, c x t about the pad origin.
    weighted = CELL_AREA_M2 * pressure
    force = weighted @ normals + use[:, None] * (weighted @ along)
    moment = weighted @ np.cross(centres, normals) + use[:, None] * (weighted @ np.cross(centres, along))
    return ContactField(
        pressure=pressure.reshape(-1, MAT_ROWS, MAT_COLS),
        friction_use=use,
        force=force,
        moment=moment,
        unheld_shear=np.asarray(shear_wanted, float) - held,
    )
