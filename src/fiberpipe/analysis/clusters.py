"""Clusters of contacting fibers: sizes, centres of mass, gyration tensors (thesis Eqs. 2.139-2.141, 4.13).

Two fibers are connected when any pair of their segments has a surface separation h = g - 2 < h_cut (the
thesis's contact; h_cut defaults to the interaction cut-off 0.66 b). Clusters are the connected components of
this contact graph (networkx; equivalent to the Hoshen-Kopelman labelling of the thesis). The input is per
*segment* (centres, axes and the fiber index of each segment), so linked-spherocylinder fibers work unchanged; a
rigid fiber is one segment.

Centre of mass across periodic and Lees-Edwards boundaries: instead of the thesis's second labelling pass over
the 26 images, each cluster is unwrapped along a breadth-first spanning tree of its contact graph. A bond a -> b
carries the minimum-image vector between the contacting segments plus the fiber-internal offsets, so
u_b = u_a + d_ab places b in the image that touches a (exact under a sheared boundary too, since the minimum
image includes the LE offset). The cluster centre is the mean of the unwrapped fiber centres (Eq. 2.139),
wrapped back into the box. A cluster whose contact loops close only up to a lattice vector spans the periodic box
(``percolating``); its centre and size are then not unique and are reported from the spanning tree.

Gyration tensor G_y = (1/S) sum (r - r_c)(r - r_c) (Eq. 2.140) with eigenvalues lambda_1 >= lambda_2 >= lambda_3.
Correction to the thesis: Eq. 2.141 writes R_g = sqrt(lambda_1^2 + lambda_2^2 + lambda_3^2) with lambda the
eigenvalues of G_y, which has units of length^2; Sec. 4.2.4 uses the square roots of the eigenvalues, which
gives the standard R_g = sqrt(lambda_1 + lambda_2 + lambda_3) = sqrt(tr G_y), used here. Likewise the volume
"lambda_1 lambda_2 lambda_3" is only a volume for the square roots: ``volume`` = sqrt(det G_y) (the thesis's
estimate, read with Sec. 4.2.4's lambdas) and ``volume_box`` = 12^(3/2) sqrt(det G_y), the volume of the uniform
cuboid with the same gyration tensor (a side a has variance a^2/12).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from .. import space
from ..physics.forces import CONTACT_CUTOFF
from .base import (
    FRAME_PARAMETERS, AnalysisError, FrameAnalysis, Parameter, count, default_cutoff, positive, row_half_length,
)
from .contacts import segment_contacts

BOX_VOLUME_FACTOR = 12.0**1.5


def fiber_centres(seg_center: np.ndarray, fiber: np.ndarray, n_fibers: int, box, offset: float):
    """Fiber centres of mass (wrapped) and each segment's vector from its fiber's centre (Eq. 2.124).

    Segments are unwrapped by the minimum image relative to the first segment of their fiber, so fibers may be
    stored either contiguous or wrapped segment by segment.
    """
    m = seg_center.shape[0]
    first = np.full(n_fibers, m, dtype=np.int64)
    np.minimum.at(first, fiber, np.arange(m))
    if np.any(first == m):
        raise AnalysisError("fiber", "every fiber index 0..n_fibers-1 needs at least one segment")
    rel = space.minimum_image(seg_center - seg_center[first[fiber]], box, offset)
    count = np.bincount(fiber, minlength=n_fibers)[:, None]
    mean_rel = np.stack([np.bincount(fiber, weights=rel[:, k], minlength=n_fibers) for k in range(3)], axis=1) / count
    cm = space.minimum_image(seg_center[first] + mean_rel, box, offset)
    return cm, rel - mean_rel[fiber]


def _unwrap(cm: np.ndarray, a: np.ndarray, b: np.ndarray, d: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """Unwrapped fiber centres: breadth-first from each cluster's root, u_q = u_p + d_pq along contact bonds.

    Level by level (vectorised over all bonds): a fiber is placed from the first bond that reaches it from an
    already placed fiber, which is a breadth-first spanning tree of its cluster.
    """
    u = cm.copy()
    placed = np.zeros(cm.shape[0], dtype=bool)
    placed[roots] = True
    src, dst, vec = np.concatenate([a, b]), np.concatenate([b, a]), np.concatenate([d, -d])
    while src.size:
        reach = placed[src] & ~placed[dst]
        if not reach.any():
            break
        new, first = np.unique(dst[reach], return_index=True)
        u[new] = u[src[reach][first]] + vec[reach][first]
        placed[new] = True
        todo = ~placed[dst]
        src, dst, vec = src[todo], dst[todo], vec[todo]
    return u


def cluster_frame(seg_center, seg_orientation, fiber, n_fibers: int, box, offset: float, half_length: float,
                  h_cut: float) -> dict:  # fmt: skip
    """One configuration: labels (largest cluster = 0), unwrapped fiber centres and per-cluster properties."""
    box = np.asarray(box, dtype=float)
    cm, rel = fiber_centres(seg_center, fiber, n_fibers, box, offset)
    c = segment_contacts(seg_center, seg_orientation, box, offset, half_length, h_cut, fiber)
    a, b = fiber[c.i], fiber[c.j]
    d = rel[c.i] + c.centre_separation - rel[c.j]  # centre of b minus centre of a, in the touching image
    swap = a > b
    a, b = np.where(swap, b, a), np.where(swap, a, b)
    d = np.where(swap[:, None], -d, d)
    _, first = np.unique(a * n_fibers + b, return_index=True)
    a, b, d = a[first], b[first], d[first]

    import networkx as nx  # here, not at the top: every analysis process imports this module (0.4 s)

    graph = nx.Graph()
    graph.add_edges_from(zip(a.tolist(), b.tolist()))
    comps = sorted((sorted(cc) for cc in nx.connected_components(graph)), key=lambda cc: (-len(cc), cc[0]))
    label = np.full(n_fibers, -1, dtype=np.int64)
    for k, comp in enumerate(comps):
        label[comp] = k
    singles = np.flatnonzero(label < 0)  # fibers without contacts are clusters of one
    label[singles] = len(comps) + np.arange(singles.size)
    comps += [[int(f)] for f in singles]
    u = _unwrap(cm, a, b, d, np.array([cc[0] for cc in comps], dtype=np.int64))
    n_cl = len(comps)
    residual = np.linalg.norm(u[b] - u[a] - d, axis=1) if a.size else np.zeros(0)
    percolating = np.zeros(n_cl, dtype=bool)
    percolating[label[a[residual > 1e-6 * float(np.min(box))]]] = True

    size = np.bincount(label, minlength=n_cl).astype(float)
    com = np.stack([np.bincount(label, weights=u[:, k], minlength=n_cl) for k in range(3)], axis=1) / size[:, None]
    dev = u - com[label]
    outer = (dev[:, :, None] * dev[:, None, :]).reshape(n_fibers, 9)
    gyr = np.stack([np.bincount(label, weights=outer[:, k], minlength=n_cl) for k in range(9)], axis=1)
    gyr = gyr.reshape(n_cl, 3, 3) / size[:, None, None]
    eig = np.clip(np.linalg.eigvalsh(gyr)[:, ::-1], 0.0, None)
    return {
        "label": label, "unwrapped": u, "size": size, "com": space.minimum_image(com, box, offset),
        "gyration": gyr, "eigenvalues": eig, "rg": np.sqrt(eig.sum(axis=1)), "volume": np.sqrt(np.prod(eig, axis=1)),
        "percolating": percolating, "n_contacts": int(c.i.size),
    }  # fmt: skip


def find_clusters(center, orientation, box, le_offset, *, half_length: float, h_cut: float = CONTACT_CUTOFF, fiber=None,
                  min_size: int = 2, major_fraction: float = 0.8, time=None) -> xr.Dataset:  # fmt: skip
    """Per-frame cluster tables for segment centres and axes (frames, M, 3) with fiber index (M,) per segment.

    ``fiber=None`` means one segment per fiber (rigid). The table (dimension ``cluster``, largest first) lists
    clusters of at least ``min_size`` fibers, padded with NaN; per-frame scalars cover all clusters.
    ``rg_major`` and ``volume_major`` are R_g / L_box and V / L_box^3 (V = 12^(3/2) sqrt(det G_y)) of the largest
    cluster in frames where it holds at least ``major_fraction`` of the fibers, NaN in the others (Fig. 4.9: the
    clusters of at least 80 % of the fibers; L_box = V_box^(1/3) of the frame's box).
    """
    x = np.asarray(center, dtype=float)
    p = np.asarray(orientation, dtype=float)
    if x.ndim == 2:
        x, p = x[None], p[None]
    n_frames, m = x.shape[:2]
    fib = np.arange(m) if fiber is None else np.asarray(fiber, dtype=np.int64)
    n_fib = int(fib.max()) + 1
    if not h_cut > -2.0:
        raise AnalysisError("h_cut", f"must exceed -2 (touching axes), got {h_cut}")
    if not 0.0 < major_fraction <= 1.0:
        raise AnalysisError("major_fraction", f"must be in (0, 1], got {major_fraction}")
    offsets = np.broadcast_to(np.asarray(le_offset, dtype=float), (n_frames,))
    frames = [cluster_frame(x[f], p[f], fib, n_fib, box, offsets[f], half_length, h_cut) for f in range(n_frames)]
    k_max = max([int(np.sum(fr["size"] >= min_size)) for fr in frames] + [1])
    tab = {
        name: np.full((n_frames, k_max) + shape, np.nan)
        for name, shape in (
            ("size", ()),
            ("com", (3,)),
            ("rg", ()),
            ("eigenvalues", (3,)),
            ("volume", ()),
            ("percolating", ()),
        )
    }
    scalars = {
        name: np.zeros(n_frames)
        for name in (
            "n_clusters",
            "n_clusters_min_size",
            "largest_size",
            "mean_size",
            "weight_average_size",
            "rg_largest",
            "n_contacts",
            "percolating_any",
        )
    }
    for f, fr in enumerate(frames):
        k = int(np.sum(fr["size"] >= min_size))
        for name, table in tab.items():
            table[f, :k] = fr[name][:k]
        s = fr["size"]
        scalars["n_clusters"][f] = s.size
        scalars["n_clusters_min_size"][f] = k
        scalars["largest_size"][f] = s[0]
        scalars["mean_size"][f] = s.mean()
        scalars["weight_average_size"][f] = np.sum(s * s) / np.sum(s)
        scalars["rg_largest"][f] = fr["rg"][0]
        scalars["n_contacts"][f] = fr["n_contacts"]
        scalars["percolating_any"][f] = float(fr["percolating"].any())
    major = scalars["largest_size"] >= major_fraction * n_fib * (1 - 1e-12)
    l_box = float(np.prod(np.asarray(box, dtype=float))) ** (1.0 / 3.0)
    rg_major = np.where(major, scalars["rg_largest"] / l_box, np.nan)
    volume_major = np.where(major, BOX_VOLUME_FACTOR * np.array([fr["volume"][0] for fr in frames]) / l_box**3, np.nan)
    fibers = "fibers"
    ds = xr.Dataset(
        {
            "label": (("frame", "fiber"), np.stack([fr["label"] for fr in frames]), {"units": "1", "long_name": "cluster of each fiber (0 = largest)"}),
            "cluster_size": (("frame", "cluster"), tab["size"], {"units": fibers}),
            "cluster_com": (("frame", "cluster", "spatial"), tab["com"], {"units": "b", "equation": "mean of unwrapped fiber centres (Eq. 2.139), wrapped"}),
            "cluster_rg": (("frame", "cluster"), tab["rg"], {"units": "b", "equation": "R_g = sqrt(tr G_y) (Eq. 2.141 corrected)"}),
            "cluster_gyration_eigenvalues": (("frame", "cluster", "eig"), tab["eigenvalues"], {"units": "b^2", "equation": "eigenvalues of G_y (Eq. 2.140)"}),
            "cluster_volume": (("frame", "cluster"), tab["volume"], {"units": "b^3", "equation": "sqrt(det G_y) (thesis estimate, Sec. 4.2.4 lambdas)"}),
            "cluster_volume_box": (("frame", "cluster"), BOX_VOLUME_FACTOR * tab["volume"], {"units": "b^3", "equation": "12^(3/2) sqrt(det G_y)"}),
            "cluster_percolating": (("frame", "cluster"), tab["percolating"], {"units": "1", "long_name": "1 if the cluster spans the periodic box"}),
            "n_clusters": ("frame", scalars["n_clusters"], {"units": "1", "long_name": "clusters including single fibers"}),
            "n_clusters_min_size": ("frame", scalars["n_clusters_min_size"], {"units": "1", "long_name": f"clusters of at least {min_size} fibers"}),
            "largest_size": ("frame", scalars["largest_size"], {"units": fibers}),
            "largest_fraction": ("frame", scalars["largest_size"] / n_fib, {"units": "1"}),
            "mean_size": ("frame", scalars["mean_size"], {"units": fibers, "long_name": "number-average cluster size"}),
            "weight_average_size": ("frame", scalars["weight_average_size"], {"units": fibers, "equation": "sum S^2 / sum S"}),
            "rg_largest": ("frame", scalars["rg_largest"], {"units": "b"}),
            "n_contacts": ("frame", scalars["n_contacts"], {"units": "1", "long_name": "segment pairs with h < h_cut"}),
            "percolating_any": ("frame", scalars["percolating_any"], {"units": "1"}),
            "rg_major": ("frame", rg_major, {"units": "L_box", "long_name": f"R_g / L_box of a largest cluster of >= {major_fraction:g} N_fib (else NaN)"}),
            "volume_major": ("frame", volume_major, {"units": "L_box^3", "long_name": f"12^(3/2) sqrt(det G_y) / L_box^3 of a largest cluster of >= {major_fraction:g} N_fib (else NaN)"}),
        },
        coords={"frame": np.arange(n_frames), "cluster": np.arange(k_max), "spatial": list("xyz")},
        attrs={"analysis": "clusters", "thesis": "Sec. 2.15.4 Eqs. 2.139-2.141, Sec. 4.2.4 Eq. 4.13", "h_cut": float(h_cut),
               "min_size": int(min_size), "half_length": float(half_length), "n_fibers": n_fib},
    )  # fmt: skip
    if time is not None:
        ds["time"] = ("frame", np.asarray(time, dtype=float), {"units": "t_s"})
    return ds


class Clusters(FrameAnalysis):
    """Kind ``clusters``: ``find_clusters`` of every frame, by fiber (the file's ``fiber_of_segment``)."""

    name = "clusters"
    description = "contact clusters: sizes, centres, gyration tensors (Eqs. 2.139-2.141)"
    parameters = FRAME_PARAMETERS + (
        positive("h_cut", None, "contact if h < h_cut (b); default the scene's cutoff", type="float?"),
        count("min_size", 2, "smallest cluster listed in the table"),
        Parameter("major_fraction", "float", 0.8,
                  "rg_major, volume_major: largest clusters of at least this fraction of the fibers",
                  low=0.0, high=1.0, low_open=True),
    )  # fmt: skip
    summary = ("n_clusters", "largest_size", "largest_fraction", "mean_size", "weight_average_size", "rg_largest",
               "n_contacts", "rg_major", "volume_major")  # fmt: skip

    def _frames(self, traj, arrays, frame, time, box):
        p, meta = self.values, traj.meta
        return find_clusters(arrays["center"], arrays["orientation"], box, arrays["le_offset"],
                             half_length=row_half_length(meta), h_cut=default_cutoff(meta, p["h_cut"]),
                             fiber=meta.fiber_of_segment, min_size=p["min_size"], major_fraction=p["major_fraction"],
                             time=time)  # fmt: skip
