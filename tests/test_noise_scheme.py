"""noise: euler | ab2 (engine.integrator) and the noise-aware orientation-jump limit, against exact statistics.

Free fibers at rest (no contacts, no shear): the trace of the translational diffusion tensor, D_par + 2 D_perp, does
not depend on the orientation, so <|r(t) - r(0)|^2> = 2 (D_par + 2 D_perp) t exactly for the Euler-Maruyama
increment, at every lag; AB2 on the noise gives (m + 1.5)/m times that over m steps (docs/simulator.md).
"""
from __future__ import annotations

import numpy as np
import pytest

from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.state import State
from fiberpipe.physics import quaternion
from fiberpipe.engine.integrator import Integrator, orientation_jump_limit
from fiberpipe.scene import build_scene

N = 4000
DT = 1e-3
LAGS = 8


def _free_run(noise: str, steps: int, dt: float = DT, n: int = N, seed: int = 5):
    scene = build_scene(dict(aspect_ratio=10.0, n_fibers=n, volume_fraction=0.002, peclet=0.0, dt=dt, t_end=steps * dt,
                             interaction=dict(f_rep=0.0), output=dict(every=steps * dt, series_every=steps), seed=seed,
                             noise=noise, allow_small_box=True))
    rng = np.random.default_rng(seed)  # free fibers: any start will do, no need for random sequential addition
    box = np.asarray(scene.box)
    axes0 = rng.normal(size=(1, n, 3))
    state = State.fresh(rng.uniform(-0.5, 0.5, size=(1, n, 3)) * box, quaternion.from_axis(axes0 / np.linalg.norm(axes0, axis=-1, keepdims=True)), box[None])
    backend = NumpyBackend(scene, state)
    positions, axes = [], []
    for k in range(steps + 1):
        backend.advance(k)
        positions.append(backend.state.unwrapped_position[0].copy())
        axes.append(backend.state.orientation[0].copy())
    return scene, np.array(positions), np.array(axes)


@pytest.mark.parametrize("noise", ["euler", "ab2"])
def test_short_lag_translational_msd(noise):
    """MSD over m steps from step 1 (AB2 history present) / (2 tr D m dt): 1 for euler, 1 + 1.5/m for ab2."""
    scene, pos, _ = _free_run(noise, LAGS + 1)
    res = scene.resistance
    rp2 = scene.aspect_ratio**2
    trace_d = 4.0 / 3.0 * rp2 * res.Y_C * (1.0 / res.X_A + 2.0 / res.Y_A)  # D_par + 2 D_perp at D_R* = 1
    for m in (1, 2, 4, LAGS):
        sq = np.sum((pos[1 + m] - pos[1]) ** 2, axis=1) / (2.0 * trace_d * m * DT)
        expected = 1.0 if noise == "euler" else 1.0 + 1.5 / m
        se = np.std(sq) / np.sqrt(N)
        assert abs(np.mean(sq) - expected) < 4.0 * se, (m, np.mean(sq), expected, se)


@pytest.mark.parametrize("noise", ["euler", "ab2"])
def test_short_lag_rotational_msd(noise):
    """<|p(t) - p(0)|^2> = 2 (1 - exp(-2 D_R* t)) with D_R* = 1 at short lags for euler; ab2 is biased by 1.5/m."""
    _, _, axes = _free_run(noise, LAGS + 1)
    for m in (1, LAGS):
        sq = np.sum((axes[1 + m] - axes[1]) ** 2, axis=1) / (2.0 * (1.0 - np.exp(-2.0 * m * DT)))
        expected = 1.0 if noise == "euler" else 1.0 + 1.5 / m
        se = np.std(sq) / np.sqrt(N)
        assert abs(np.mean(sq) - expected) < 4.0 * se, (m, np.mean(sq), expected, se)


@pytest.mark.parametrize("noise", ["euler", "ab2"])
def test_turn_angle_tail_behind_the_orientation_jump_limit(noise):
    """One step's turn of a free axis has P(theta > t) = exp(-t^2/(4 k D_R* dt)) (k = 1 euler, 2.5 ab2), the law
    orientation_jump_limit extrapolates to 1e-9: checked where it predicts 5 % and 0.5 %."""
    dt = 2e-3  # the case: the fixed 0.5 rad check tripped here with ab2 (P = 3.7e-6 per fiber-step)
    _, _, axes = _free_run(noise, 2, dt=dt, n=20000)
    theta = np.arccos(np.clip(np.sum(axes[2] * axes[1], axis=1), -1.0, 1.0))
    k = Integrator(noise).brownian_variance_factor
    for prob in (0.05, 0.005):
        t = np.sqrt(-4.0 * k * dt * np.log(prob))
        frac = np.mean(theta > t)
        assert abs(frac - prob) < 4.0 * np.sqrt(prob / theta.size), (t, frac, prob)
    limit = orientation_jump_limit(1.0, dt, Integrator(noise))
    assert 0.5 + np.sqrt(-4.0 * k * dt * np.log(1e-9)) == pytest.approx(limit)
    assert limit > 0.5 and limit < 0.5 * np.pi
