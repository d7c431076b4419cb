"""Contact clusters across periodic and Lees-Edwards boundaries (analysis.clusters)."""

import numpy as np
import pytest

from fiberpipe import space
from fiberpipe.analysis.clusters import BOX_VOLUME_FACTOR, find_clusters

BOX = np.array([30.0, 32.0, 34.0])
RP = 3.0
EY = np.array([0.0, 1.0, 0.0])


def same_point(a, b, offset):
    """Equal up to a vector of the (sheared) periodic lattice."""
    return np.linalg.norm(space.minimum_image(np.asarray(a) - np.asarray(b), BOX, offset)) < 1e-9


def run(x, p, offset, **kw):
    return find_clusters(space.minimum_image(np.asarray(x, float), BOX, offset), np.asarray(p, float), BOX, offset,
                         half_length=RP, h_cut=0.66, **kw)  # fmt: skip


def test_pair_split_by_periodic_boundary_is_one_cluster():
    x = [[BOX[0] / 2 - 1.05, 0.0, 0.0], [-BOX[0] / 2 + 1.05, 0.0, 0.0], [0.0, 8.0, 8.0]]
    ds = run(x, [EY, EY, EY], 0.0)
    assert ds.n_clusters.values[0] == 2 and ds.largest_size.values[0] == 2
    assert ds.label.values[0, 0] == ds.label.values[0, 1] != ds.label.values[0, 2]
    assert same_point(ds.cluster_com.values[0, 0], [BOX[0] / 2, 0.0, 0.0], 0.0)
    # two fibers 2.1 apart: G_y = diag(1.05^2, 0, 0), R_g = 1.05
    np.testing.assert_allclose(ds.cluster_gyration_eigenvalues.values[0, 0], [1.05**2, 0, 0], atol=1e-12)
    assert ds.cluster_rg.values[0, 0] == pytest.approx(1.05)
    assert ds.cluster_percolating.values[0, 0] == 0


@pytest.mark.parametrize("offset", [7.3, -11.9])
def test_pair_split_by_sheared_boundary_is_one_cluster(offset):
    # B's image above the box sits at (x_B + offset, y, z_B + L_z): touching A there
    a = [4.0, 2.0, BOX[2] / 2 - 1.05]
    b = [4.0 - offset, 2.0, -BOX[2] / 2 + 1.05]
    ds = run([a, b], [EY, EY], offset)
    assert ds.largest_size.values[0] == 2 and ds.n_contacts.values[0] == 1
    assert same_point(ds.cluster_com.values[0, 0], [4.0, 2.0, BOX[2] / 2], offset)
    # without the offset the same two fibers do not touch
    assert find_clusters(space.minimum_image(np.array([a, b]), BOX, offset), np.array([EY, EY]), BOX, 0.0,
                         half_length=RP, h_cut=0.66).largest_size.values[0] == 1  # fmt: skip


def test_chain_across_a_sheared_corner():
    offset = 5.5
    # a chain of crossed fibers, 2.3 apart, winding through the x face and then the sheared z face
    pts = np.array([[BOX[0] / 2 - 2.0 + 2.3 * k, 0.0, BOX[2] / 2 - 4.0 + 1.5 * k] for k in range(5)])
    p = [np.array([0.0, 1.0, 0.0]) if k % 2 else np.array([1.0, 0.0, 1.0]) / np.sqrt(2) for k in range(5)]
    ds = run(pts, p, offset)
    assert ds.largest_size.values[0] == 5
    assert same_point(ds.cluster_com.values[0, 0], pts.mean(axis=0), offset)
    dev = pts - pts.mean(axis=0)
    assert ds.cluster_rg.values[0, 0] == pytest.approx(np.sqrt(np.mean(np.sum(dev * dev, axis=1))))


def test_gyration_volume_of_a_cuboid_lattice():
    g = np.stack(np.meshgrid(*(np.arange(6) * 2.1,) * 3, indexing="ij"), axis=-1).reshape(-1, 3) - 5.25
    ds = find_clusters(g, np.tile([1.0, 0.0, 0.0], (216, 1)), np.array([60.0, 60.0, 60.0]), 0.0, half_length=0.5,
                       h_cut=0.2)  # fmt: skip
    assert ds.largest_size.values[0] == 216
    var = np.var(np.arange(6) * 2.1)
    np.testing.assert_allclose(ds.cluster_gyration_eigenvalues.values[0, 0], [var] * 3, rtol=1e-12)
    assert ds.cluster_rg.values[0, 0] == pytest.approx(np.sqrt(3 * var))
    assert ds.cluster_volume.values[0, 0] == pytest.approx(var**1.5)
    assert ds.cluster_volume_box.values[0, 0] == pytest.approx(BOX_VOLUME_FACTOR * var**1.5)


def test_a_cluster_spanning_the_box_is_flagged():
    n = int(BOX[0] / 2.1)
    x = np.column_stack([np.arange(n) * BOX[0] / n - BOX[0] / 2, np.zeros(n), np.zeros(n)])
    ds = run(x, np.tile(EY, (n, 1)), 0.0)
    assert ds.largest_size.values[0] == n and ds.percolating_any.values[0] == 1


def test_segmented_fibers_are_clustered_per_fiber():
    # fiber 0: two segments, one on each side of the x face; fiber 1 touches only the second segment
    l = 1.5
    seg = np.array([[BOX[0] / 2 - l, 0.0, 0.0], [-BOX[0] / 2 + l, 0.0, 0.0], [-BOX[0] / 2 + l, 2.1, 0.0],
                    [5.0, 5.0, 5.0], [5.0 + 2 * l, 5.0, 5.0]])  # fmt: skip
    axes = np.array([[1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0]])
    fiber = np.array([0, 0, 1, 2, 2])
    ds = find_clusters(space.minimum_image(seg, BOX, 0.0), axes, BOX, 0.0, half_length=l, h_cut=0.66, fiber=fiber)
    assert ds.sizes["fiber"] == 3
    lab = ds.label.values[0]
    assert lab[0] == lab[1] != lab[2]
    # fiber 0's centre is on the face (x = L/2), fiber 1's is at x = -L/2 + l, y = 2.1
    expected = (np.array([BOX[0] / 2, 0.0, 0.0]) + np.array([BOX[0] / 2 + l, 2.1, 0.0])) / 2
    assert same_point(ds.cluster_com.values[0, 0], expected, 0.0)
    # fiber 1 touches both segments of fiber 0 (which meet at the face); fiber 2's own two segments are no contact
    assert ds.n_contacts.values[0] == 2


def test_separated_fibers_stay_single():
    x = [[0.0, 0.0, 0.0], [2.0 + 0.7, 0.0, 0.0]]  # h = 0.7 > 0.66
    ds = run(x, [EY, EY], 0.0)
    assert ds.n_clusters.values[0] == 2 and ds.n_clusters_min_size.values[0] == 0 and ds.n_contacts.values[0] == 0
