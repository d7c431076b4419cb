"""The Adams-Bashforth 2 step is second order where the dynamics are smooth (no contacts, no friction events):
halving dt divides the error by 4. This is what makes the error estimates of the speed-accuracy sweeps and of
`suggest-dt --check-accuracy` (which assumes only first order, to cover contact events) meaningful."""
import numpy as np
import pytest

from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend
from fiberpipe.engine.flexible import initial_flexible_state
from fiberpipe.physics.resistance import resistance_functions
from fiberpipe.scene import load_scene
from fiberpipe.speed_accuracy import jeffery_scene


def test_rigid_jeffery_period_error_falls_fourfold_per_halving():
    """An isolated non-Brownian rod: the period's error against the exact 2 pi (r_e + 1/r_e) (Eq. 1.14)."""
    exact = resistance_functions(10.0).jeffery_period
    errors = [abs(jeffery_scene(dt).values["jeffery_period"] - exact) / exact for dt in (0.2, 0.1, 0.05)]
    assert errors[0] > 1e-4  # resolved far above round-off
    for coarse, fine in zip(errors, errors[1:]):
        assert coarse / fine == pytest.approx(4.0, rel=0.15)


@pytest.mark.slow  # > 7 s on the 2-core machine: the default set stays under 5 min
@pytest.mark.filterwarnings("ignore:the smallest box side")
def test_linked_fiber_in_shear_converges_at_second_order():
    """A twisted, bent 5-segment fiber alone in shear (hydrodynamic, joint and elastic terms, regrowth, no contacts),
    to t = 1 at dt = 1e-3, 5e-4, 2.5e-4 (below the elastic limit 2e-3): the change of the segment centres and axes
    between successive halvings falls fourfold (Richardson: error ~ dt^2)."""
    base = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "box": [200.0] * 3, "allow_small_box": True,
            "n_fibers": 1, "bend_angle": 0.6, "twist_angle": 0.3, "shear_rate": 1.0, "t_end": 1.0}  # fmt: skip
    finals = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        scene = load_scene({**base, "dt": dt})
        assert dt < scene.elastic_dt_limit
        backend = NumpyFlexibleBackend(scene, initial_flexible_state(scene))
        backend.advance(int(round(1.0 / dt)))
        finals.append((backend.state.position.copy(), backend.state.orientation.copy()))
    for k in (0, 1):  # centres, axes
        d_coarse = np.abs(finals[0][k] - finals[1][k]).max()
        d_fine = np.abs(finals[1][k] - finals[2][k]).max()
        assert d_fine > 1e-10  # resolved above round-off
        assert d_coarse / d_fine == pytest.approx(4.0, rel=0.15)
