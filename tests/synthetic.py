"""Synthetic configurations with known answers, for the analysis tests and the benchmark (not physics).

Positions are in b in a box centred on the origin; orientations are unit vectors. ``write_trajectory`` writes a
minimal file with the variables and attributes of docs/trajectory.md that the analyses read.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
import yaml

from fiberpipe import space
from fiberpipe.physics import quaternion as quat


def unit_vectors(rng, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def uniform_positions(rng, n: int, box) -> np.ndarray:
    box = np.asarray(box, dtype=float)
    return (rng.random((n, 3)) - 0.5) * box


def triangular_layer(nx: int, ny: int, a: float, z: float = 0.0):
    """A triangular lattice of spacing a in the xy plane (ny even), centred; returns (positions, Lx, Ly)."""
    if ny % 2:
        raise ValueError("ny must be even for a periodic triangular lattice")
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x = a * (i + 0.5 * (j % 2))
    y = a * np.sqrt(3.0) / 2.0 * j
    lx, ly = nx * a, ny * a * np.sqrt(3.0) / 2.0
    pos = np.stack([x.ravel() - lx / 2 + a / 4, y.ravel() - ly / 2 + a / 4, np.full(x.size, z)], axis=1)
    return pos, lx, ly


def layered(rng, n_layers: int, per_layer: int, spacing: float, width: float, jitter: float = 0.0,
            lattice_a: float | None = None):  # fmt: skip
    """Layers normal to z, one ``spacing`` apart, fibers along z; random (or triangular) in-plane positions.

    Returns (positions (N, 3), orientations (N, 3), box). With ``lattice_a`` each layer is a triangular lattice
    (per_layer is then ignored and the in-plane box follows the lattice).
    """
    lz = n_layers * spacing
    if lattice_a is not None:
        nx = max(2, round(width / lattice_a))
        ny = max(2, 2 * round(width / (lattice_a * np.sqrt(3.0))))
        layer, lx, ly = triangular_layer(nx, ny, lattice_a)
    else:
        lx = ly = width
        layer = None
    pos = []
    for k in range(n_layers):
        z = -lz / 2 + (k + 0.5) * spacing
        if layer is None:
            xy = (rng.random((per_layer, 2)) - 0.5) * [lx, ly]
        else:
            xy = layer[:, :2]
        p = np.column_stack([xy, np.full(len(xy), z)])
        p[:, 2] += jitter * rng.normal(size=len(xy))
        pos.append(p)
    pos = np.concatenate(pos)
    box = np.array([lx, ly, lz])
    pos = space.minimum_image(pos, box, 0.0)
    return pos, np.tile([0.0, 0.0, 1.0], (pos.shape[0], 1)), box


def translational_walk(rng, n: int, frames: int, dt: float, diffusivity: float, box):
    """Brownian paths: unwrapped (frames, n, 3) and wrapped centres, each component of variance 2 D dt per frame."""
    start = uniform_positions(rng, n, box)
    steps = rng.normal(scale=np.sqrt(2.0 * diffusivity * dt), size=(frames - 1, n, 3))
    unwrapped = start + np.concatenate([np.zeros((1, n, 3)), np.cumsum(steps, axis=0)])
    return unwrapped, space.minimum_image(unwrapped, np.asarray(box, dtype=float), 0.0)


def rotational_walk(rng, n: int, frames: int, dt: float, rotational_diffusivity: float, substeps: int = 20):
    """Isotropic rotational diffusion of quaternions: small random rotations with <phi_k^2> = 2 D_R dt_sub each.

    Returns (quaternions (frames, n, 4), axes (frames, n, 3)); <p(0).p(t)> = exp(-2 D_R t).
    """
    q = quat.from_axis(unit_vectors(rng, n))
    out = [q]
    h = dt / substeps
    for _ in range(frames - 1):
        for _ in range(substeps):
            phi = rng.normal(scale=np.sqrt(2.0 * rotational_diffusivity * h), size=(n, 3))
            angle = np.linalg.norm(phi, axis=1, keepdims=True)
            k = phi / np.maximum(angle, 1e-300)
            dq = np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * k], axis=1)  # rotation about lab-frame k
            q = quat.normalise(_multiply(dq, q))
        out.append(q)
    qs = np.stack(out)
    return qs, quat.axis(qs)


def brownian_rods(rng, n: int, frames: int, dt: float, d_par: float, d_perp: float, d_rot: float, box,
                  substeps: int = 10):  # fmt: skip
    """Free anisotropic Brownian rods: body-frame steps with variances 2 D_par h (axis) and 2 D_perp h (normal),
    and isotropic rotational diffusion D_rot, in ``substeps`` steps per frame.

    Returns (unwrapped centres (frames, n, 3), quaternions (frames, n, 4), axes (frames, n, 3)).
    """
    q = quat.from_axis(unit_vectors(rng, n))
    r = uniform_positions(rng, n, box)
    h = dt / substeps
    scale = np.sqrt(2.0 * h * np.array([d_perp, d_perp, d_par]))
    rs, qs = [r.copy()], [q]
    for _ in range(frames - 1):
        for _ in range(substeps):
            body = rng.normal(size=(n, 3)) * scale  # components along x_hat, y_hat, p
            r = r + np.einsum("nba,nb->na", quat.rotation_matrix(q), body)  # lab = R^T body
            phi = rng.normal(scale=np.sqrt(2.0 * d_rot * h), size=(n, 3))
            angle = np.linalg.norm(phi, axis=1, keepdims=True)
            k = phi / np.maximum(angle, 1e-300)
            q = quat.normalise(_multiply(np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * k], axis=1), q))
        rs.append(r.copy())
        qs.append(q)
    qs = np.stack(qs)
    return np.stack(rs), qs, quat.axis(qs)


def _multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a b of quaternions (..., 4) stored (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)  # fmt: skip


def write_trajectory(path, *, center, orientation, time, box, aspect_ratio: float, le_offset=0.0, unwrapped=None,
                     quaternion=None, shear_rate: float = 0.0, peclet: float = 0.0, series: dict | None = None,
                     time_unit: str = "t_s = 1/D_R (rotational diffusivity of an isolated fiber)", scene: dict | None = None) -> None:  # fmt: skip
    """A minimal trajectory file in the layout of docs/trajectory.md (frames (F, N, 3) arrays)."""
    center = np.asarray(center, dtype=float)
    n_frames, n = center.shape[:2]
    if quaternion is None:
        quaternion = quat.from_axis(np.asarray(orientation, dtype=float))
    data = {
        "time": ("frame", np.asarray(time, dtype=float), {"units": "picosecond"}),
        "center": (("frame", "fiber", "spatial"), center),
        "unwrapped_center": (
            ("frame", "fiber", "spatial"),
            center if unwrapped is None else np.asarray(unwrapped, dtype=float),
        ),
        "orientation": (("frame", "fiber", "spatial"), np.asarray(orientation, dtype=float)),
        "quaternion": (("frame", "fiber", "quaternion"), np.asarray(quaternion, dtype=float)),
        "step": ("frame", np.arange(n_frames, dtype=np.int32)),
        "strain": ("frame", shear_rate * np.asarray(time, dtype=float)),
        "le_offset": ("frame", np.broadcast_to(np.asarray(le_offset, dtype=float), (n_frames,)).copy()),
        "box": ("spatial", np.asarray(box, dtype=float)),
    }
    if series is not None:
        t = np.asarray(series["time"], dtype=float)
        data["series_step"] = ("series", np.arange(t.size, dtype=np.int32))
        data["series_time"] = ("series", t)
        for key in ("stress", "stress_virial", "stress_stresslet", "stress_brownian"):
            if key in series:
                data[f"series_{key}"] = (("series", "stress_component"), np.asarray(series[key], dtype=float))
        if "order_S" in series:
            data["series_order_S"] = ("series", np.asarray(series["order_S"], dtype=float))
    cfg = {"aspect_ratio": float(aspect_ratio), "n_fibers": int(n), "brownian": True, "peclet": float(peclet),
           "interaction": {"cutoff": 0.66}, **(scene or {})}  # fmt: skip
    ds = xr.Dataset(data, attrs={
        "Conventions": "AMBER", "ConventionVersion": "1.0", "program": "fiberpipe", "title": "synthetic",
        "scene": yaml.safe_dump(cfg), "replica": np.int32(0), "peclet": float(peclet), "shear_rate": float(shear_rate),
        "aspect_ratio": float(aspect_ratio), "n_fibers": np.int32(n), "time_unit": time_unit, "complete": "true",
    })  # fmt: skip
    ds.to_netcdf(path, format="NETCDF3_64BIT")
