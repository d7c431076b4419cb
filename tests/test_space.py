"""Lees-Edwards periodic geometry against explicit enumeration of the sheared images."""
import numpy as np
import pytest

from fiberpipe import space

BOX = np.array([30.0, 20.0, 25.0])


def enumerate_images(s, box, offset):
    """Shortest of s + n_x a + n_y b + n_z c over a block of images, c = (offset, 0, Lz)."""
    cell = space.cell_matrix(box, offset)
    best = None
    for nx in range(-3, 4):
        for ny in range(-2, 3):
            for nz in range(-2, 3):
                v = s + nx * cell[0] + ny * cell[1] + nz * cell[2]
                if best is None or v @ v < best @ best - 1e-12:
                    best = v
    return best


@pytest.mark.parametrize("offset", [0.0, 7.3, -14.9, 12.0])
def test_minimum_image_matches_enumeration(rng, offset):
    x = rng.uniform(-0.5, 0.5, size=(200, 3)) * BOX
    y = rng.uniform(-0.5, 0.5, size=(200, 3)) * BOX
    got = space.minimum_image(y - x, BOX, offset)
    for k in range(200):
        expect = enumerate_images(y[k] - x[k], BOX, offset)
        # the LE rule picks the z image first; it is the true minimum whenever the pair is closer than
        # half the smallest side, which is what the simulator guarantees for interacting pairs
        if np.linalg.norm(expect) < 0.5 * BOX.min():
            assert np.allclose(got[k], expect)


def test_pair_straddling_sheared_boundary_sees_shifted_image():
    # fiber i just below the top face, j just above the bottom face: its image above is shifted by +offset
    offset = 6.0
    ri = np.array([1.0, 0.0, 12.0])
    rj = np.array([7.5, 0.0, -12.0])
    # j's image above the box sits at (x_j + offset, y_j, z_j + Lz) = (13.5, 0, 13): separation (12.5, 0, 1)
    s = space.minimum_image(rj - ri, BOX, offset)
    assert np.allclose(s, [12.5, 0.0, 1.0])
    rj2 = np.array([1.0 - 6.0, 0.0, -12.0])  # upper image at x = 1.0: directly above i
    assert np.allclose(space.minimum_image(rj2 - ri, BOX, offset), [0.0, 0.0, 1.0])


def test_wrap_returns_positions_inside_and_consistent_shift(rng):
    r = rng.uniform(-40, 40, size=(500, 3))
    wrapped, shift, crossings = space.wrap(r, BOX, 5.0)
    assert np.all(np.abs(wrapped) <= 0.5 * BOX + 1e-12)
    assert np.allclose(wrapped - shift, r)
    # every wrapped point is a lattice image of the original
    assert np.allclose(space.minimum_image(wrapped - r, BOX, 5.0), 0.0, atol=1e-9)
    assert np.allclose(crossings, np.round(r[:, 2] / BOX[2]))


def test_offset_grows_with_shear_rate_times_Lz_and_wraps():
    off = 0.0
    for _ in range(100):
        off = space.advance_offset(off, 2.0, BOX, 0.05)
    total = 2.0 * BOX[2] * 0.05 * 100
    assert off == pytest.approx(total - np.round(total / BOX[0]) * BOX[0])
    assert -BOX[0] / 2 <= off <= BOX[0] / 2
