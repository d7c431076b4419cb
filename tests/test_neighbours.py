"""Cell list and Verlet list against brute force, including Lees-Edwards boundaries under shear."""
import numpy as np
import pytest

from fiberpipe import space
from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.initial import initial_state
from fiberpipe.engine.neighbours import _brute_force_pairs, _sorted, candidate_pairs
from fiberpipe.physics.geometry import segment_contact
from fiberpipe.scene import load_scene


@pytest.mark.parametrize("offset", [0.0, 3.7, -11.2])
def test_candidate_search_equals_brute_force(rng, offset):
    box = np.array([48.0, 36.0, 60.0])
    x = rng.uniform(-0.5, 0.5, size=(1500, 3)) * box
    got = candidate_pairs(x, box, offset, 9.0)
    ref = _sorted(*_brute_force_pairs(x, box, offset, 9.0), len(x))
    assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])


def interacting_pairs(state, scene):
    pos, p = state.position[0], state.orientation[0]
    i, j = _brute_force_pairs(pos, state.box[0], state.le_offset[0], 2 * scene.half_length + scene.contact_gap)
    s = space.minimum_image(pos[j] - pos[i], state.box[0], state.le_offset[0])
    g = segment_contact(s, p[i], p[j], scene.half_length).gap
    keep = g < scene.contact_gap
    return set(zip(i[keep].tolist(), j[keep].tolist()))


def test_verlet_list_holds_every_interacting_pair_under_shear():
    """Through rebuilds and a moving LE offset, every pair within the contact gap is in the list."""
    sc = load_scene({"aspect_ratio": 5.0, "n_fibers": 400, "volume_fraction": 0.15, "peclet": 50.0, "dt": 2e-5,
                     "t_end": 1.0, "neighbour": {"skin": 0.6}, "seed": 3})
    b = NumpyBackend(sc, initial_state(sc))
    checked = 0
    for target in range(25, 1001, 25):
        b.advance(target)
        listed = set(zip(b.lists[0].i.tolist(), b.lists[0].j.tolist()))
        missing = interacting_pairs(b.state, sc) - listed
        assert not missing, f"step {target}: interacting pairs missing from the Verlet list: {sorted(missing)[:5]}"
        checked += 1
    assert b.pair_builds >= 3, "the test must cross several rebuilds to mean anything"
    assert abs(b.state.le_offset[0]) > 0 or b.state.strain[0] > 0
