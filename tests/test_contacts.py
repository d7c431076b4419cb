"""Contact forces: action-reaction, torque balance, and fibers pressed together by shear do not overlap."""
import numpy as np
import pytest

from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.rigid import RigidModel
from fiberpipe.engine.state import State
from fiberpipe.physics import quaternion
from fiberpipe.scene import load_scene


def two_fiber_scene(**extra):
    cfg = {"aspect_ratio": 5.0, "n_fibers": 2, "box": [60.0, 60.0, 60.0], "peclet": 1.0, "brownian": False,
           "dt": 1e-4, "t_end": 1.0, "output": {"every": 0.01, "series_every": 10}}
    cfg.update(extra)
    return load_scene(cfg)


def test_forces_are_equal_and_opposite_and_torques_balance(rng):
    sc = two_fiber_scene()
    model = RigidModel(sc)
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 2.3]])
    p = rng.normal(size=(2, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    it = model.interactions(pos, p, np.array(sc.box), 0.0, np.array([0]), np.array([1]))
    assert np.linalg.norm(it.force[0]) > 0
    assert np.allclose(it.force[0], -it.force[1])
    # angular momentum balance about the origin: sum_i (r_i x F_i + T_i (in b F_s)) = 0 for central forces
    # acting at the two ends of the normal segment, whose arms differ only along n
    torque_bfs = it.torque / model.torque_factor
    total = np.cross(pos[0], it.force[0]) + np.cross(pos[1], it.force[1]) + torque_bfs.sum(axis=0)
    assert np.allclose(total, 0.0, atol=1e-10 * np.linalg.norm(it.force[0]) * 10)


@pytest.mark.slow  # 50 000 steps, ~36 s on the 2-core machine
def test_sheared_pair_collides_without_overlap_and_passes():
    """Two crossed fibers stacked in the gradient direction are driven together by the shear flow."""
    sc = two_fiber_scene(dt=2e-4, t_end=10.0)
    pos = np.array([[[-5.0, 0.0, 1.2], [5.0, 0.0, -1.2]]])
    q = quaternion.from_axis(np.array([[0.0, 1.0, 0.0], [0.0, 0.7, 0.7]]))[None]
    b = NumpyBackend(sc, State.fresh(pos, q, np.array([sc.box])))
    min_gap, touched = np.inf, False
    for target in range(200, 50001, 200):
        b.advance(target)
        g = b._inter[0].min_gap
        min_gap = min(min_gap, g)
        touched |= g < sc.interaction.cutoff
    assert touched, "the fibers never met: the test set-up is wrong"
    # repulsion balances the hydrodynamic squeeze long before the surfaces overlap
    assert min_gap > -0.05
    # they passed each other: i is now downstream of j (relative x reversed)
    dx = b.state.unwrapped_position[0, 0, 0] - b.state.unwrapped_position[0, 1, 0]
    assert dx > 0
