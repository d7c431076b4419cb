"""The flexible model on the CuPy backend (backends/cupy_flexible.py) against the NumPy reference.

Each test runs twice: on a CUDA device with cupy (marker gpu, skipped without one) and on the CPU (marker slow),
with the kernels of kernels/flexible.cu compiled for the host (-DFP_HOST_EMULATION, nvcc as the host compiler
driver) behind a stub ``cupy`` of numpy arrays, which checks the backend's host logic and the kernels' formulas
without a GPU.
"""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

from parity import fiber_at_rest_in_its_equilibrium_shape
from conftest import require_cuda
from emulated_cupy import emulated_module

from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend
from fiberpipe.engine.errors import BlowUp
from fiberpipe.engine.flexible import initial_flexible_state
from fiberpipe.scene import load_scene

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "validation"))
from gpu_flexible_validation import PARITY_SCENE, relative  # noqa: E402  (validation/: the device-side validation program)

pytestmark = pytest.mark.filterwarnings("ignore:the smallest box side")


@pytest.fixture(params=[pytest.param("gpu", marks=pytest.mark.gpu), pytest.param("emulated", marks=pytest.mark.slow)])
def gpu_flexible(request, monkeypatch):
    """The cupy_flexible module on the device, or on the CPU behind the stub."""
    if request.param == "gpu":
        require_cuda()
        yield importlib.import_module("fiberpipe.backends.cupy_flexible")
        return
    yield from emulated_module(monkeypatch, "fiberpipe.backends.cupy_flexible")


def test_a_sheared_attracting_frictional_run_follows_numpy(gpu_flexible):
    sc = load_scene(PARITY_SCENE)
    st = initial_flexible_state(sc)
    ref = NumpyFlexibleBackend(sc, st)
    dev = gpu_flexible.CupyFlexibleBackend(sc, st)
    rec_ref, rec_dev = ref.advance(200), dev.advance(200)
    a, b = dev.state, ref.state
    assert relative(a.position, b.position) < 1e-10
    assert relative(a.quaternion, b.quaternion) < 1e-10
    assert relative(a.joint_force, b.joint_force) < 1e-10
    assert relative(a.velocity_prev, b.velocity_prev) < 1e-10
    for e_dev, e_ref in zip(dev._eval, ref._eval):
        assert e_ref.friction_candidates > 5 and e_ref.contacts > 20  # the scene exercises what it should
        assert (e_dev.contacts, e_dev.friction_candidates, e_dev.friction_contacts) == (e_ref.contacts, e_ref.friction_candidates, e_ref.friction_contacts)
        assert e_dev.worst_pair == e_ref.worst_pair and abs(e_dev.min_gap - e_ref.min_gap) < 1e-12
        assert relative(e_dev.Y, e_ref.Y) < 1e-10 and relative(e_dev.theta, e_ref.theta) < 1e-10
        assert relative(e_dev.friction_force, e_ref.friction_force) < 1e-10
    assert any(e.friction_contacts < e.friction_candidates for e in ref._eval)  # Coulomb breaking happened
    for x, y in zip(rec_dev + dev.observe(), rec_ref + ref.observe()):
        assert relative(x.stress, y.stress) < 1e-10 and abs(x.elastic_energy - y.elastic_energy) <= 1e-10 * y.elastic_energy + 1e-20
    assert dev.pair_builds == ref.pair_builds > 0 and np.any(b.unwrap_shift != 0.0)


def test_equilibrium_shape_is_kept_at_rest(gpu_flexible):
    sc, st = fiber_at_rest_in_its_equilibrium_shape()
    dev = gpu_flexible.CupyFlexibleBackend(sc, st)
    assert float(dev.model.elastic_energy(dev._eval[0]).sum()) < 1e-20
    dev.advance(500)
    assert np.max(np.abs(dev.state.position - st.position)) < 1e-12
    assert np.max(np.abs(dev.state.quaternion - st.quaternion)) < 1e-12


def test_blow_up_raises_with_the_last_good_state(gpu_flexible):
    # a repulsion far too stiff for dt across a long range (h_nor = 5 b): NumPy stops at step 3 with a runaway overlap
    cfg = {**PARITY_SCENE, "replicas": 1, "n_fibers": 30, "box": [70.0] * 3, "dt": 1e-3, "cutoffs": {"normal": 5.0},
           "interaction": {"f_rep": 4e3, "a_rep": 2.0}}
    sc = load_scene(cfg)
    st = initial_flexible_state(sc)
    with pytest.raises(BlowUp) as ref:
        NumpyFlexibleBackend(sc, st).advance(100)
    dev = gpu_flexible.CupyFlexibleBackend(sc, st)
    with pytest.raises(BlowUp) as got:
        dev.advance(100)
    assert got.value.step == ref.value.step > 1 and got.value.reason == ref.value.reason == "overlap" and "dt = 0.001" in str(got.value)
    assert got.value.last_good.step == got.value.step - 1 and dev.state.step == got.value.step - 1
