"""Initial configurations: random sequential addition, an aligned lattice, or the last frame of a trajectory."""
from __future__ import annotations

import math
import time

import numpy as np

from .. import space
from ..physics import quaternion
from ..physics.geometry import segment_contact
from .state import State

MAX_ATTEMPTS_PER_FIBER = 5_000
INITIAL_GAP = 0.2
"""Surface gap (b) kept between randomly added fibers, so the first steps do not start inside the stiff repulsion."""


LATTICE_KINDS = {"lattice": "rectangular", "hexagonal": "hexagonal"}
"""Scene ``init`` values of the lattice starts -> lattice kind of ``aligned_lattice``."""


class InitialisationError(ValueError):
    pass


PLACEMENT_REPORT_SECONDS = 10.0
"""Random placement reports its progress (logger 'fiberpipe') at most this often."""
PLACEMENT_TIME_LIMIT = 600.0
"""Random placement gives up when the fibers still to place would take longer than this at the current rate."""


class PlacementMonitor:
    """Progress and give-up rule of a random sequential addition: ``attempt(placed)`` after every trial.

    It logs ``placed k of n fibers`` every PLACEMENT_REPORT_SECONDS, and raises InitialisationError (naming
    the key ``init`` and why) when the acceptance rate of the last report interval projects more than
    PLACEMENT_TIME_LIMIT for the rest (the rate only falls as the box fills, so the projection is optimistic).
    """

    def __init__(self, n: int, volume_fraction: float | None = None, what: str = "fibers"):
        import logging

        self.log = logging.getLogger("fiberpipe")
        self.n, self.what, self.phi = n, what, volume_fraction
        self.t0 = self.t_report = time.perf_counter()
        self.attempts = self.window_attempts = 0
        self.window_placed = 0

    def attempt(self, placed: int) -> None:
        self.attempts += 1
        self.window_attempts += 1
        if self.attempts % 64:
            return
        now = time.perf_counter()
        if now - self.t_report < PLACEMENT_REPORT_SECONDS:
            return
        rate = (placed - self.window_placed) / (now - self.t_report)  # fibers per second
        accept = (placed - self.window_placed) / max(self.window_attempts, 1)
        left = self.n - placed
        eta = left / rate if rate > 0 else math.inf
        self.log.info(f"random placement: {placed} of {self.n} {self.what} placed after {now - self.t0:.0f} s"
                      f" (acceptance {accept:.2%} lately; at least {eta:,.0f} s more)")  # fmt: skip
        if eta > PLACEMENT_TIME_LIMIT:
            phi = f" (volume fraction {self.phi:.3g})" if self.phi is not None else ""
            raise InitialisationError(
                f"config key 'init': random sequential addition gave up after {now - self.t0:.0f} s with {placed} of"
                f" {self.n} {self.what} placed: at the current acceptance ({accept:.2%}) the rest would take more than"
                f" {PLACEMENT_TIME_LIMIT:.0f} s; the scene is too dense for init: random{phi}, use init: lattice or"
                f" hexagonal")  # fmt: skip
        self.t_report, self.window_attempts, self.window_placed = now, 0, placed


def random_sequential_addition(n: int, box, half_length: float, rng: np.random.Generator, min_gap: float = 0.0):
    """Place n fibers one at a time at uniform positions and orientations, rejecting any overlap (h < min_gap).

    A coarse hash of cells one fiber length + contact wide keeps each test local. Raises when a fiber cannot
    be placed (the volume fraction is too high for random addition: use init: lattice).
    """
    box = np.asarray(box, dtype=float)
    reach = 2.0 * half_length + 2.0 + min_gap
    n_cells = np.maximum(np.floor(box / reach).astype(int), 1)
    width = box / n_cells
    cells: dict[tuple[int, int, int], list[int]] = {}
    pos = np.empty((n, 3))
    axes = np.empty((n, 3))
    monitor = PlacementMonitor(n, n * (2 * math.pi * half_length + 4 * math.pi / 3) / float(np.prod(box)))
    for k in range(n):
        for attempt in range(MAX_ATTEMPTS_PER_FIBER):
            monitor.attempt(k)
            r = (rng.random(3) - 0.5) * box
            p = rng.normal(size=3)
            p /= np.linalg.norm(p)
            c = np.floor((r + 0.5 * box) / width).astype(int) % n_cells
            neigh = []
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        neigh.extend(cells.get(tuple((c + (dx, dy, dz)) % n_cells), ()))
            if neigh:
                idx = np.unique(np.asarray(neigh))
                s = space.minimum_image(pos[idx] - r, box, 0.0)
                g = segment_contact(s, np.broadcast_to(p, s.shape), axes[idx], half_length).gap
                if np.any(g - 2.0 < min_gap):
                    continue
            pos[k], axes[k] = r, p
            cells.setdefault(tuple(c), []).append(k)
            break
        else:
            raise InitialisationError(
                f"config key 'init': random sequential addition placed only {k} of {n} fibers after"
                f" {MAX_ATTEMPTS_PER_FIBER} attempts for the next;"
                " the volume fraction is too high for init: random, use init: lattice")
    return pos, axes


LATTICE_GAP = 0.1
"""Surface gap (b) between neighbouring fibers of a lattice start, along and across the fibers."""
DENSE_LATTICE_GAPS = (0.1, 0.07, 0.05, 0.03, 0.02)
"""Gaps tried, largest first, where the lattice does not fit with LATTICE_GAP (the densest phase-map points, e.g.
r_p = 2 at phi* = 0.8). Even 0.02 b is an overlap-free start: the thesis law's force there, 150 exp(-0.4) F_s,
relaxes at a_rep f / Y^A per t_s, far below 1/dt for any stable dt."""


def lattice_gap(n: int, box, half_length: float, kind: str = "rectangular") -> float:
    """The largest gap of DENSE_LATTICE_GAPS at which n fibers fit as a ``kind`` lattice (else the error of the
    smallest)."""
    for gap in DENSE_LATTICE_GAPS:
        try:
            lattice_shape(n, box, half_length, gap, kind)
            return gap
        except InitialisationError as exc:
            error = exc
    raise error


def aligned_lattice(n: int, box, half_length: float, gap: float = LATTICE_GAP, kind: str = "rectangular"):
    """n fibers aligned with the flow direction x, in layers normal to x (Sec. 3.2.2).

    ``kind = "rectangular"``: the thesis's start, a rectangular lattice in each layer. ``kind = "hexagonal"``:
    a triangular lattice in each layer with every layer the same (AAA stacking, the smectic-B/solid structure
    of Sec. 1.3.2); it packs up to phi ~ 0.78 at r_p = 5 against ~0.66, and lets a short run keep a solid
    that the thesis's t* = 100 runs reach from the rectangular start. Where the box holds more sites than
    fibers, the vacancies are spread evenly. Raises InitialisationError when n fibers do not fit.
    """
    box = np.asarray(box, dtype=float)
    n_axis, ny, nz = lattice_shape(n, box, half_length, gap, kind)
    dy, dz = box[1] / ny, box[2] / nz
    ix, iy, iz = np.meshgrid(np.arange(n_axis), np.arange(ny), np.arange(nz), indexing="ij")
    stagger = 0.5 * (iz % 2) if kind == "hexagonal" else 0.0
    sites = np.stack([(ix + 0.5) * box[0] / n_axis, (iy + 0.5 + stagger) * dy, (iz + 0.5) * dz], axis=-1).reshape(-1, 3)
    if kind == "hexagonal":  # spread the vacancies over the whole lattice
        sites = sites[np.floor(np.arange(n) * (len(sites) / n)).astype(int)]
    sites = sites[:n] - 0.5 * box
    axes = np.tile([1.0, 0.0, 0.0], (n, 1))
    return sites, axes


def lattice_shape(n: int, box, half_length: float, gap: float = LATTICE_GAP, kind: str = "rectangular"):
    """(layers along x, rows along y, rows along z) of the lattice start, or InitialisationError if n fibers
    do not fit with surface gaps >= ``gap``. A hexagonal layer has an even number of z rows (periodic
    stagger) and the (ny, nz) that give the largest nearest-neighbour distance."""
    if kind not in ("rectangular", "hexagonal"):
        raise ValueError(f"lattice kind must be 'rectangular' or 'hexagonal', got {kind!r}")
    box = np.asarray(box, dtype=float)
    length = 2.0 * half_length + 2.0 + gap
    n_axis = int(box[0] // length)
    if n_axis < 1:
        raise InitialisationError(f"box side Lx = {box[0]:.2f} b is shorter than one fiber ({length:.2f} b)")
    per_layer = math.ceil(n / n_axis)
    if kind == "rectangular":
        ny = math.ceil(math.sqrt(per_layer * box[1] / box[2]))
        nz = math.ceil(per_layer / ny)
        spacing = min(box[1] / ny, box[2] / nz)
    else:
        best = None
        for ny in range(1, per_layer + 1):
            nz = math.ceil(per_layer / ny)
            nz += nz % 2
            dy, dz = box[1] / ny, box[2] / nz
            d = min(dy, math.hypot(0.5 * dy, dz), 2.0 * dz)  # in-row, diagonal, and same-column rows two apart
            if best is None or d > best[0]:
                best = (d, ny, nz)
        spacing, ny, nz = best
    if spacing < 2.0 + gap:
        raise InitialisationError(
            f"{n} aligned fibers do not fit in the box as a {kind} lattice: transverse spacing {spacing:.3f} b < "
            f"{2 + gap} b" + ("; init: hexagonal packs denser" if kind == "rectangular" else ""))
    return n_axis, ny, nz


def last_init_frame(path: str, n_rows: int, box, *, flexible: bool, variables=("center", "quaternion")) -> dict:
    """The checked last frame of an ``init:`` trajectory (io/reader.py: complete, untruncated, no fill values),
    refused with a message naming the key when it does not fit the scene (rows of the fiber dimension, box)."""
    from ..io.reader import TrajectoryError, open_trajectory

    try:
        with open_trajectory(path, purpose="init:") as traj:
            meta = traj.meta
            model = "flexible" if flexible else "rigid"
            if meta.model != model or meta.n_rows != n_rows:
                raise InitialisationError(f"config key 'init': {path} is a {meta.model} trajectory of {meta.n_rows}"
                                          f" fibers/segments, the scene is {model} with {n_rows}")  # fmt: skip
            names = list(variables) + (["frame_box"] if "frame_box" in traj.ds.variables else [])
            frame = traj.frame(-1, names)
            file_box = frame.get("frame_box", np.asarray(traj.ds["box"].values, dtype=float))
    except TrajectoryError as exc:
        raise InitialisationError(f"config key 'init': {exc}") from None
    if not np.allclose(file_box, box, rtol=1e-9):
        raise InitialisationError(f"config key 'init': {path} ends with box {np.asarray(file_box).tolist()}, the scene's"
                                  f" box is {list(box)}")  # fmt: skip
    return frame


def from_trajectory(path: str, n: int, box):
    """Centres and quaternions of the last frame of a (checked) rigid fiberpipe trajectory."""
    frame = last_init_frame(path, n, box, flexible=False)
    return np.asarray(frame["center"], dtype=float), np.asarray(frame["quaternion"], dtype=float)


def initial_state(scene) -> State:
    """A rigid scene's initial State (every replica gets its own configuration from its own seed); the flexible
    model's is engine.flexible.initial_flexible_state (fiberpipe.models picks by model)."""
    R, n, box = scene.replicas, scene.n_fibers, np.asarray(scene.box)
    positions, quats = [], []
    for r in range(R):
        if scene.init == "random":
            rng = np.random.default_rng([*scene.noise_key(r), 0x1A17])
            pos, axes = random_sequential_addition(n, box, scene.half_length, rng, min_gap=INITIAL_GAP)
            q = quaternion.from_axis(axes)
        elif scene.init in LATTICE_KINDS:
            kind = LATTICE_KINDS[scene.init]
            pos, axes = aligned_lattice(n, box, scene.half_length, gap=lattice_gap(n, box, scene.half_length, kind), kind=kind)
            q = quaternion.from_axis(axes)
        else:
            pos, q = from_trajectory(scene.init, n, box)
        positions.append(pos)
        quats.append(q)
    state = State.fresh(np.stack(positions), np.stack(quats), np.tile(box, (R, 1)))
    if scene.mass > 0:
        thermal_velocities(scene, state)
    return state


def thermal_velocities(scene, state: State) -> None:
    """Maxwell-Boltzmann translational and angular velocities for the inertial model (equipartition per axis).

    k_B T = (4/3) r_p^2 Y^C D_R* in F_s b (translation, mass m*) and Y^C D_R* in T_s (rotation, I*, Eq. A.8).
    """
    y_c = scene.resistance.Y_C
    i_perp, i_par = scene.moments_of_inertia
    inertia = np.array([i_perp, i_perp, i_par])
    for r, d_r in enumerate(scene.rotational_diffusivities):
        rng = np.random.default_rng([*scene.noise_key(r), 0x7E1])
        R = quaternion.rotation_matrix(state.quaternion[r])
        v_body = rng.normal(size=(scene.n_fibers, 3)) * np.sqrt(4.0 / 3.0 * scene.aspect_ratio**2 * y_c * d_r / scene.mass)
        w_body = rng.normal(size=(scene.n_fibers, 3)) * np.sqrt(y_c * d_r / inertia)
        state.velocity_prev[r] = np.einsum("nji,nj->ni", R, v_body)
        state.angular_velocity[r] = np.einsum("nji,nj->ni", R, w_body)
