"""Lattice starts (engine.initial): no overlaps by brute force, the densities they reach, the hexagonal order."""

import numpy as np
import pytest

from fiberpipe import space
from fiberpipe.analysis.hexatic import hexatic_order
from fiberpipe.engine.initial import LATTICE_GAP, InitialisationError, aligned_lattice, initial_state, lattice_shape
from fiberpipe.physics.geometry import segment_contact
from fiberpipe.scene import ConfigError, build_scene, fiber_volume

RP = 5.0


def min_surface_gap(pos, axes, box):
    """Smallest surface gap over all pairs (brute force, minimum image)."""
    n = len(pos)
    i, j = np.triu_indices(n, 1)
    s = space.minimum_image(pos[j] - pos[i], box, 0.0)
    return float(np.min(segment_contact(s, axes[i], axes[j], RP).gap - 2.0))


def cubic_box(n, phi):
    return np.full(3, (n * fiber_volume(RP) / phi) ** (1.0 / 3.0))


@pytest.mark.parametrize("kind, n, phi", [("rectangular", 342, 0.45), ("hexagonal", 395, 0.52), ("hexagonal", 947, 0.7),
                                          ("hexagonal", 1015, 0.75)])  # fmt: skip
def test_lattice_start_keeps_the_gap(kind, n, phi):
    box = cubic_box(n, phi)
    pos, axes = aligned_lattice(n, box, RP, kind=kind)
    assert pos.shape == (n, 3) and np.allclose(axes, [1.0, 0.0, 0.0])
    assert np.all(np.abs(pos) <= 0.5 * box + 1e-12)
    assert min_surface_gap(pos, axes, box) >= LATTICE_GAP - 1e-9


def test_hexagonal_packs_where_the_rectangular_lattice_cannot():
    box = cubic_box(947, 0.7)
    with pytest.raises(InitialisationError, match="hexagonal packs denser"):
        lattice_shape(947, box, RP, kind="rectangular")
    n_axis, ny, nz = lattice_shape(947, box, RP, kind="hexagonal")
    assert nz % 2 == 0 and n_axis * ny * nz >= 947
    with pytest.raises(InitialisationError, match="hexagonal lattice"):
        lattice_shape(1200, cubic_box(1200, 0.85), RP, kind="hexagonal")


def test_hexagonal_layers_have_six_fold_bond_order():
    # a box commensurate with the triangular lattice (ny = 8, nz = 10 rows of spacing 2.4 b): psi6 = 1 exactly
    a = 2.4
    box = np.array([2 * (2 * RP + 2 + LATTICE_GAP) + 0.01, 8 * a, 10 * a * np.sqrt(3) / 2])
    pos, axes = aligned_lattice(2 * 8 * 10, box, RP, kind="hexagonal")
    h = hexatic_order(pos, box, 0.0, half_length=RP, director=[1.0, 0.0, 0.0])
    assert float(h.psi6_local[0]) == pytest.approx(1.0, abs=1e-12)
    assert float(h.psi6[0]) == pytest.approx(1.0, abs=1e-12)
    rect, _ = aligned_lattice(2 * 8 * 10, box, RP, kind="rectangular")
    assert float(hexatic_order(rect, box, 0.0, half_length=RP, director=[1.0, 0.0, 0.0]).psi6_local[0]) < 0.9


def test_scene_init_hexagonal_and_bad_values():
    sc = build_scene({"aspect_ratio": RP, "n_fibers": 947, "volume_fraction": 0.7, "init": "hexagonal", "dt": 1e-5,
                      "t_end": 1e-5})  # fmt: skip
    st = initial_state(sc)
    assert st.position.shape == (1, 947, 3)
    with pytest.raises(ConfigError, match="'init'.*hexagonal"):
        build_scene({"aspect_ratio": RP, "n_fibers": 10, "volume_fraction": 0.1, "init": "hex"})
