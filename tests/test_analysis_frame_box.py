"""Analyses of a trajectory whose box changes from frame to frame (drying, Eq. 4.6) use each frame's box
(``frame_box``), checked against brute force on the true box of every frame."""
import numpy as np
import pytest
import xarray as xr

from fiberpipe.analysis.runner import run as analyze
from synthetic import write_trajectory

HALF_LENGTH = 3.0
SIDES = np.array([40.0, 34.0, 28.0, 24.0])  # the box shrinks affinely, as while drying
BIN_SIDE = 6.0
H_CUT = 0.66  # the synthetic file's interaction cutoff


@pytest.fixture(scope="module")
def shrinking(tmp_path_factory):
    """Rods along y, all overlapping in y, so that the distance of two axes is their minimum-image distance in xz."""
    rng = np.random.default_rng(7)
    n = 40
    xz = (rng.random((n, 2)) - 0.5) * SIDES[0]
    y = rng.uniform(-1.0, 1.0, n)
    center = np.zeros((SIDES.size, n, 3))
    for f, side in enumerate(SIDES):
        center[f, :, 0], center[f, :, 2] = (xz * side / SIDES[0]).T
        center[f, :, 1] = y
    orientation = np.broadcast_to([0.0, 1.0, 0.0], center.shape).copy()
    path = tmp_path_factory.mktemp("box") / "shrinking.nc"
    write_trajectory(path, center=center, orientation=orientation, time=np.arange(SIDES.size, dtype=float),
                     box=[SIDES[0]] * 3, aspect_ratio=HALF_LENGTH)  # fmt: skip
    with xr.open_dataset(path, decode_times=False) as ds:
        ds = ds.load()
    ds["frame_box"] = (("frame", "spatial"), np.repeat(SIDES[:, None], 3, axis=1))
    ds.to_netcdf(path, format="NETCDF3_64BIT")
    return path, center


def brute_pairs(c: np.ndarray, side: float) -> list[tuple[int, int]]:
    """Pairs with surface separation below H_CUT: axis distance in xz by the minimum image of the true box."""
    out = []
    for i in range(len(c)):
        for j in range(i + 1, len(c)):
            d = c[j, [0, 2]] - c[i, [0, 2]]
            d -= side * np.round(d / side)
            if np.hypot(*d) - 2.0 < H_CUT:
                out.append((i, j))
    return out


def brute_largest(n: int, pairs) -> int:
    root = list(range(n))

    def find(a):
        while root[a] != a:
            root[a] = root[root[a]]
            a = root[a]
        return a

    for i, j in pairs:
        root[find(i)] = find(j)
    return int(np.max(np.bincount([find(i) for i in range(n)])))


def brute_intensity(c: np.ndarray, side: float) -> float:
    """Eq. 2.142 with bins tiling the true box."""
    nb = int(round(side / BIN_SIDE))
    v = 2.0 * np.pi * HALF_LENGTH + 4.0 * np.pi / 3.0
    idx = np.floor((c + side / 2) / side * nb).astype(int) % nb
    counts = np.zeros((nb, nb, nb))
    np.add.at(counts, tuple(idx.T), 1.0)
    local = counts * v / (side / nb) ** 3
    phi = len(c) * v / side**3
    return float(np.mean((local - phi) ** 2) / (phi * (1 - phi)))


def test_clusters_contacts_and_segregation_use_the_box_of_each_frame(shrinking, tmp_path):
    path, center = shrinking
    cl = analyze("clusters", [str(path)], str(tmp_path / "cl.nc"), start=0.0, block=1.0)
    el = analyze("elastic", [str(path)], str(tmp_path / "el.nc"), start=0.0, block=1.0)
    sg = analyze("segregation", [str(path)], str(tmp_path / "sg.nc"), start=0.0, block=1.0, bin_side=BIN_SIDE)
    largest, n_pairs = [], []
    for f, side in enumerate(SIDES):
        pairs = brute_pairs(center[f], side)
        largest.append(brute_largest(center.shape[1], pairs))
        n_pairs.append(len(pairs))
        assert float(sg["phi"].values[0, f]) == pytest.approx(center.shape[1] * (2 * np.pi * 3 + 4 * np.pi / 3) / side**3)
        assert float(sg["intensity"].values[0, f]) == pytest.approx(brute_intensity(center[f], side), rel=1e-9)
    assert cl["largest_size"].values[0].tolist() == largest
    assert el["n_close_pairs"].values[0].tolist() == n_pairs
    # the configuration tells the boxes apart: contacts appear as the box shrinks
    assert n_pairs[0] < n_pairs[-1] and largest[0] < largest[-1]
