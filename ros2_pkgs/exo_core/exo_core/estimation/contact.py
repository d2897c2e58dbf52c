"""Contact muscles: the seat pads' VFPs (seed 000 section 2.3) and the feet's ground contact.

Each contact point carries five non-negative actuators acting on the human along
    u_0 = n,   u_1..4 = n + mu t_k,   t_k in {+along, -along, +across, -across}   (not normalised).
Convention: an actuator's force f_k is the normal load it carries; its force vector is f_k u_k.
The point's force F = (f_0 + sum f_k) n + mu sum f_k t_k therefore has normal part N = sum f and
|tangential part| <= mu sum_{k>0} f_k <= mu N along each tangent: F lies in the friction
pyramid by construction. All five share the point's strength S, so 0 <= f_k <= S.

Seat strengths follow seed 000 eq. (1) per mat row; a cell with zero measured pressure is
inactive and gets no actuators at all. Numbers: config/contact.yaml.

Columns reach the generalized coordinates through Jacobians the caller supplies:
`contact_block` takes one (3, nv) point Jacobian per point (any model); `rigid_contact_block`
takes the carrying body's (6, nv) world-aligned frame Jacobian and factors C = J6^T W, W the
actuator wrenches [u; (p - o) x u] about the frame origin o, the fast form for the solver.
Seat pads and soles are grids fixed on a posed surface (`SurfaceFrame`): their actuator
wrenches about the surface origin are device constants, computed once, and a frame only moves
them with one 6 x 6 transform (C = (J6^T X) W_surface), so nothing per cell is recomputed.
"""

from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Mapping, Sequence

import numpy as np

from exo_core import config
from exo_core.devices.seat_pad import CELL_AREA_M2, MAT_COLS, MAT_ROWS, Side, pad_grid, strength_gradient
from exo_core.qp.factored import FactoredMatrix, MatrixBlock
from exo_core.estimation.recruitment import ColumnBlock
from exo_core.estimation.spatial import skew

ACTUATORS_PER_POINT = 5
EDGE_NAMES = ("n", "+along", "-along", "+across", "-across")
GRAVITY = 9.81


class ContactInputError(ValueError):
    """Contact data of the wrong shape or with impossible values."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"contact {what}: {problem}")
        self.what = what
        self.problem = problem


@dataclass(frozen=True)
class SeatConfig:
    """Seed 000 eq. (1), S_ij = S0 [c1 + (i - 1)(c2 - c1)/39]; the defaults are config/contact.yaml's."""

    s0: float = 10.0  # N; seed 000 studied 5..150 N without stating an optimum: a value inside that range
    c1: float = 0.8  # seed 000 section 3.2: c1 = 0.8, c2 = 1.2 gave the CoP closest to the measured one
    c2: float = 1.2


@dataclass(frozen=True)
class FeetConfig:
    """Sole node grid and strength; the defaults are config/contact.yaml's `feet` (a project
    choice); its `seed000_feet` are seed 000's (AnyBody's GRF prediction), which the sweep uses.

    A node's strength is `node_strength_n` (N) or `node_strength_body_weight` times the body
    weight: exactly one of the two is given."""

    rows: int = 5
    cols: int = 3
    length: float = 0.24  # m
    width: float = 0.09  # m
    node_strength_body_weight: float | None = 0.1  # normal strength per node, fraction of body weight
    node_strength_n: float | None = None  # normal strength per node, N

    def __post_init__(self) -> None:
        if (self.node_strength_n is None) == (self.node_strength_body_weight is None):
            raise ContactInputError("feet", "give exactly one of node_strength_n and node_strength_body_weight")

    def node_strength(self, body_mass: float) -> float:
        """Strength (N) of each node's five actuators for a subject of `body_mass` kg."""
        if self.node_strength_n is not None:
            return float(self.node_strength_n)
        return float(self.node_strength_body_weight) * body_mass * GRAVITY


def feet_config_from_mapping(data: Mapping) -> FeetConfig:
    """A feet block of config/contact.yaml: one giving node_strength_n (N) has no fraction."""
    data = dict(data)
    if "node_strength_n" in data:
        data.setdefault("node_strength_body_weight", None)
    return FeetConfig(**data)


@dataclass(frozen=True)
class ContactConfig:
    friction_coefficient: float = 0.5  # the project brief's value (config/contact.yaml)
    seat: SeatConfig = SeatConfig()
    feet: FeetConfig = FeetConfig()


def contact_config_from_mapping(data: Mapping, feet: str = "feet") -> ContactConfig:
    """`feet` names the block of the soles ("feet": the live estimator's; "seed000_feet")."""
    return ContactConfig(
        friction_coefficient=float(data.get("friction_coefficient", ContactConfig.friction_coefficient)),
        seat=SeatConfig(**data.get("seat", {})),
        feet=feet_config_from_mapping(data.get(feet, {})),
    )


def load_contact_config(feet: str = "feet") -> ContactConfig:
    """From config/contact.yaml (exo_core.config finds and parses it), with its `feet` block."""
    return contact_config_from_mapping(config.load("contact", required=("seat", feet)), feet)


@dataclass(frozen=True)
class SurfaceFrame:
    """Where a rigid surface's grid sits: world rotation and origin of the surface frame, and
    each actuator's wrench [u; c x u] about that origin in surface axes (constant per device).

    Why: a seat pad's grid is fixed in its pad frame, so the (6, 5K) actuator wrenches about
    any world point are one 6 x 6 transform of these instead of K cross products per frame."""

    rotation: np.ndarray  # (3, 3) world from surface
    origin: np.ndarray  # (3,) world
    wrenches: np.ndarray  # (6, 5K), surface axes, about the surface origin


@dataclass(frozen=True)
class ContactPoints:
    """Active contact points of one surface. Positions and pyramid directions are given in the
    surface frame when `surface` is set (the world ones are then computed when first read: the
    estimator's hot path never needs them), else directly in the world frame."""

    kind: str  # "seat_r", "seat_l", "sole_r", "sole_l"
    strength: np.ndarray  # (K,)
    index: np.ndarray  # (K,) flat cell index (row-major 40 x 20) or node index
    local_points: np.ndarray  # (K, 3)
    local_directions: np.ndarray  # (K, 5, 3) u_0..u_4 as in the module docstring
    surface: SurfaceFrame | None = None  # for points fixed on a posed rigid surface (seat pads)

    @cached_property
    def points(self) -> np.ndarray:
        """(K, 3) world positions."""
        if self.surface is None:
            return self.local_points
        return self.local_points @ self.surface.rotation.T + self.surface.origin

    @cached_property
    def directions(self) -> np.ndarray:
        """(K, 5, 3) world pyramid directions."""
        return self.local_directions if self.surface is None else self.local_directions @ self.surface.rotation.T

    def __len__(self) -> int:
        return len(self.index)


def pyramid_directions(normal: np.ndarray, along: np.ndarray, across: np.ndarray, mu: float) -> np.ndarray:
    """(K, 5, 3): n, n + mu a, n - mu a, n + mu c, n - mu c."""
    n = normal[:, None, :]
    signs = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=float)
    return n + mu * (signs[None, :, 0, None] * along[:, None, :] + signs[None, :, 1, None] * across[:, None, :])


def _wrenches_about(points: np.ndarray, directions: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(6, 5K) wrench [u; (p - o) x u] of each actuator of points (K, 3) with directions (K, 5, 3)."""
    r = (points - np.asarray(origin, float))[:, None, :]
    return np.concatenate([directions, np.cross(r, directions)], axis=2).reshape(-1, 6).T


def _surface_constants(points: np.ndarray, normals: np.ndarray, along: np.ndarray, across: np.ndarray,
                       mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A surface grid's points, pyramid directions and actuator wrenches about the surface
    origin, in surface axes: constants shared by every frame, so made read-only."""
    directions = pyramid_directions(normals, along, across, mu)
    wrenches = np.ascontiguousarray(_wrenches_about(points, directions, np.zeros(3)))
    points = np.array(points, dtype=float)
    for a in (points, directions, wrenches):
        a.setflags(write=False)
    return points, directions, wrenches


@lru_cache(maxsize=8)
def _pad_actuators(side: Side, mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pad-frame cell centres (800, 3), pyramid directions (800, 5, 3) and actuator wrenches
    about the pad origin (6, 4000): the device's constants, computed once per side."""
    return _surface_constants(*pad_grid(side).flat(), mu)


def seat_strength(pressure: np.ndarray, seat: SeatConfig) -> np.ndarray:
    """(40, 20) seed 000 eq. (1): the row's strength where P > 0, 0 where P == 0."""
    pressure = np.asarray(pressure, dtype=float)
    if pressure.shape != (MAT_ROWS, MAT_COLS):
        raise ContactInputError("pressure", f"shape {pressure.shape}, expected ({MAT_ROWS}, {MAT_COLS})")
    if not (pressure.min() >= 0 and pressure.max() < np.inf):  # False for NaN too (it propagates)
        raise ContactInputError("pressure", "NaN, infinite or negative cells (validate the mat image first)")
    rows = strength_gradient(seat.s0, seat.c1, seat.c2)
    return np.where(pressure > 0, rows[:, None], 0.0)


def seat_contacts(
    side: Side, pressure: np.ndarray, pad_rotation: np.ndarray, pad_origin: np.ndarray, config: ContactConfig
) -> ContactPoints:
    """Active VFPs of one pad, posed in the world by the pad frame's rotation and origin."""
    strength = seat_strength(pressure, config.seat).reshape(-1)
    index, centres, directions, wrenches = _loaded_cells(side, float(config.friction_coefficient),
                                                         (strength > 0).tobytes())
    # Copies: the world points are computed later from these, and a caller's pose may be a
    # view into pinocchio Data that the next kinematics call overwrites.
    R = np.array(pad_rotation, dtype=float)
    origin = np.array(pad_origin, dtype=float)
    return ContactPoints(
        kind=f"seat_{side[0]}",
        strength=strength[index],
        index=index,
        local_points=centres,
        local_directions=directions,
        surface=SurfaceFrame(R, origin, wrenches),
    )


@lru_cache(maxsize=8)
def _loaded_cells(side: Side, mu: float, loaded: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Flat indices, pad-frame centres, pyramid directions and actuator wrenches of the loaded
    cells (`loaded`: the (800,) bool mask's bytes), read-only.

    Why cached: a seated subject loads the same cells frame after frame, and gathering the
    (6, 5K) wrenches of thousands of actuators cost more than the rest of the pad's columns."""
    active = np.flatnonzero(np.frombuffer(loaded, dtype=bool))
    centres, directions, wrenches = _pad_actuators(side, mu)
    columns = (ACTUATORS_PER_POINT * active[:, None] + np.arange(ACTUATORS_PER_POINT)).reshape(-1)
    out = (active, centres[active], directions[active], np.ascontiguousarray(wrenches[:, columns]))
    for a in out:
        a.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def _sole_actuators(feet: FeetConfig, mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sole-frame node grid (rows*cols, 3), pyramid directions and actuator wrenches about the
    sole origin: the frame has its origin at the heel on the floor, x along the foot, z up."""
    u = (np.arange(feet.rows) + 0.5) / feet.rows * feet.length
    v = ((np.arange(feet.cols) + 0.5) / feet.cols - 0.5) * feet.width
    uu, vv = np.meshgrid(u, v, indexing="ij")
    nodes = np.stack([uu.reshape(-1), vv.reshape(-1), np.zeros(uu.size)], axis=1)
    z, x, y = (np.tile(e, (len(nodes), 1)) for e in np.eye(3)[[2, 0, 1]])
    return _surface_constants(nodes, z, x, y, mu)


def sole_contacts(side: Side, heel: np.ndarray, heading: float, body_mass: float, config: ContactConfig) -> ContactPoints:
    """Ground contact muscles under one foot: a node grid on the floor from the heel point
    forward along `heading` (rad about world z), centred across the sole; normal world z,
    pyramid edges along and across the foot."""
    strength = config.feet.node_strength(body_mass)
    return floor_contacts(f"sole_{side[0]}", heel, heading, strength, config.feet, float(config.friction_coefficient))


def floor_contacts(kind: str, heel: np.ndarray, heading: float, strength: float, grid: FeetConfig,
                   mu: float, floor_z: float = 0.0) -> ContactPoints:
    """Contact muscles of a support on the floor (a sole, a chair foot): `grid`'s node grid from
    `heel` (x, y) forward along `heading` (rad about world z) at height `floor_z`, normal world z,
    each node of normal strength `strength` (N) and friction coefficient `mu`."""
    nodes, directions, wrenches = _sole_actuators(grid, float(mu))
    c, s = np.cos(heading), np.sin(heading)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    origin = np.array([heel[0], heel[1], floor_z])
    k = len(nodes)
    return ContactPoints(
        kind=kind,
        strength=np.full(k, float(strength)),
        index=np.arange(k),
        local_points=nodes,
        local_directions=directions,
        surface=SurfaceFrame(rotation, origin, wrenches),
    )


class ContactLabels(Sequence[str]):
    """`<kind>_<cell or node>_<edge>` per actuator, formatted only when read (a full grid has
    thousands, and a frame reads almost none of them)."""

    def __init__(self, kind: str, index: np.ndarray) -> None:
        self.kind = kind
        self.index = np.asarray(index)

    def __len__(self) -> int:
        return ACTUATORS_PER_POINT * len(self.index)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return tuple(self[k] for k in range(*i.indices(len(self))))
        point, edge = divmod(i if i >= 0 else i + len(self), ACTUATORS_PER_POINT)
        if not 0 <= point < len(self.index):
            raise IndexError(i)
        return f"{self.kind}_{int(self.index[point])}_{EDGE_NAMES[edge]}"


def _block(contacts: ContactPoints, C: FactoredMatrix) -> ColumnBlock:
    strength = np.repeat(contacts.strength, ACTUATORS_PER_POINT)
    ids = (ACTUATORS_PER_POINT * np.asarray(contacts.index)[:, None] + np.arange(ACTUATORS_PER_POINT)).reshape(-1)
    return ColumnBlock(contacts.kind, C, strength, np.zeros_like(strength), strength.copy(),
                       ContactLabels(contacts.kind, contacts.index), ids)


def contact_block(contacts: ContactPoints, point_jacobians: np.ndarray) -> ColumnBlock:
    """Columns J_p^T u from (K, 3, nv) point Jacobians (world axes), dense."""
    J = np.asarray(point_jacobians, dtype=float)
    if J.ndim != 3 or J.shape[:2] != (len(contacts), 3):
        raise ContactInputError("jacobians", f"shape {J.shape}, expected ({len(contacts)}, 3, nv)")
    columns = np.einsum("kav,kda->vkd", J, contacts.directions).reshape(J.shape[2], -1)
    return _block(contacts, FactoredMatrix(J.shape[2], (MatrixBlock(None, columns),)))


def actuator_wrenches(contacts: ContactPoints, origin: np.ndarray) -> np.ndarray:
    """(6, 5K) wrench [u; (p - o) x u] of each actuator about `origin`, world axes."""
    if contacts.surface is not None:
        return surface_to_world(contacts.surface, origin) @ contacts.surface.wrenches
    return _wrenches_about(contacts.points, contacts.directions, origin)


def surface_to_world(surface: SurfaceFrame, origin: np.ndarray) -> np.ndarray:
    """(6, 6) map of a wrench about the surface origin in surface axes to one about `origin`
    in world axes: [F; M] -> [R F; R M + (o_s - origin) x R F]."""
    R = surface.rotation
    X = np.zeros((6, 6))
    X[:3, :3] = R
    X[3:, 3:] = R
    X[3:, :3] = skew(surface.origin - np.asarray(origin, float)) @ R
    return X


def rigid_contact_block(contacts: ContactPoints, frame_jacobian: np.ndarray, frame_origin: np.ndarray) -> ColumnBlock:
    """Columns J6^T [u; r x u] for points fixed to one body: J6 (6, nv) is the [linear; angular]
    Jacobian of a frame of that body at `frame_origin`, world-aligned (pinocchio
    LOCAL_WORLD_ALIGNED). Equal to `contact_block` with J_p = J_lin - [p - o]x J_ang."""
    J6 = np.asarray(frame_jacobian, dtype=float)
    if J6.ndim != 2 or J6.shape[0] != 6:
        raise ContactInputError("frame Jacobian", f"shape {J6.shape}, expected (6, nv)")
    if contacts.surface is not None:  # C = J6^T X W_surface: keep the constant factor as it is
        left, right = J6.T @ surface_to_world(contacts.surface, frame_origin), contacts.surface.wrenches
    else:
        left, right = J6.T, actuator_wrenches(contacts, frame_origin)
    return _block(contacts, FactoredMatrix(J6.shape[1], (MatrixBlock(left, right),)))


def point_forces(contacts: ContactPoints, forces: np.ndarray) -> np.ndarray:
    """(K, 3) force of each point on the human, from its 5K actuator forces."""
    f = np.asarray(forces, dtype=float).reshape(len(contacts), ACTUATORS_PER_POINT)
    return np.einsum("kd,kda->ka", f, contacts.directions)


def resultant_wrench(contacts: ContactPoints, forces: np.ndarray, about: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total force and moment about `about` (world axes) of the surface on the human."""
    if contacts.surface is not None:
        w = surface_to_world(contacts.surface, about) @ (contacts.surface.wrenches @ np.asarray(forces, float))
        return w[:3], w[3:]
    F = point_forces(contacts, forces)
    return F.sum(axis=0), np.cross(contacts.points - np.asarray(about, float), F).sum(axis=0)


def seat_pressure_image(contacts: ContactPoints, forces: np.ndarray) -> np.ndarray:
    """(40, 20) estimated pressure (Pa): each cell's normal load over its area, 0 where inactive."""
    normal_load = np.asarray(forces, float).reshape(len(contacts), ACTUATORS_PER_POINT).sum(axis=1)
    image = np.zeros(MAT_ROWS * MAT_COLS)
    image[contacts.index] = normal_load / CELL_AREA_M2
    return image.reshape(MAT_ROWS, MAT_COLS)
