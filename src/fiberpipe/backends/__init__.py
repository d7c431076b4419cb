"""Array backends behind one interface: ``numpy`` (reference, float64), ``cupy`` (CUDA RawKernels) and ``cpu``
(the same kernels' per-fibre / per-segment bodies compiled for the host), for the rigid model (numpy_backend,
cupy_backend, cpu_backend) and the flexible one (numpy_flexible, cupy_flexible, cpu_flexible). ``auto`` is ``cpu``
where the scene is one it runs (linked fibres, or rigid without inertia) and its engine builds, else ``numpy``; ``cpu`` where the engine cannot
build falls back to ``numpy`` with a one-line notice.

A backend is built from a Scene and an initial State and offers:

* ``advance(target_step)`` -> list[SeriesRecord]: step until ``state.step == target_step``, returning the
  series records of every step k in [start, target) with k % series_every == 0;
* ``observe()`` -> SeriesRecord of the current state (used for the final entry);
* ``state`` -> the current State on the host;
* it raises ``fiberpipe.engine.errors.BlowUp`` (carrying the last good State) on NaN or runaway overlap.
"""
from __future__ import annotations

import importlib
import warnings

BACKENDS = {
    ("rigid", "numpy"): ("numpy_backend", "NumpyBackend"),
    ("rigid", "cupy"): ("cupy_backend", "CupyBackend"),
    ("rigid", "cpu"): ("cpu_backend", "CpuBackend"),
    ("flexible", "numpy"): ("numpy_flexible", "NumpyFlexibleBackend"),
    ("flexible", "cupy"): ("cupy_flexible", "CupyFlexibleBackend"),
    ("flexible", "cpu"): ("cpu_flexible", "CpuFlexibleBackend"),
}
"""(model, backend name) -> (module of this package, class)."""


def get_backend(name: str, model: str = "rigid"):
    """The backend class for a scene's ``backend`` key (and ``model``: 'rigid' or 'flexible')."""
    if (model, name) not in BACKENDS:
        allowed = ", ".join(repr(b) for m, b in BACKENDS if m == model)
        raise ValueError(f"unknown backend {name!r} for model {model!r}; allowed: {allowed}")
    module, cls = BACKENDS[(model, name)]
    try:
        return getattr(importlib.import_module(f"{__name__}.{module}"), cls)
    except ImportError as exc:  # cupy missing or no GPU
        if name == "numpy":
            raise
        raise RuntimeError(f"backend {name!r} is unavailable here: {exc}") from exc


def resolve(scene) -> str:
    """The backend a scene runs on: its ``backend`` key with ``auto`` and an unbuildable ``cpu`` resolved."""
    name = scene.backend
    if name not in ("cpu", "auto"):
        return name
    flexible = getattr(scene, "model", "rigid") == "flexible"
    if name == "auto" and not flexible and scene.mass > 0:
        return "numpy"  # the rigid cpu engine has no inertia
    from .cpu_build import EngineUnavailable, load_engine
    from .cpu_flexible import load_flexible_engine

    try:
        load_flexible_engine() if flexible else load_engine()
    except EngineUnavailable as exc:
        warnings.warn(f"backend {name!r}: {exc}; running on the NumPy backend instead")
        return "numpy"
    return "cpu"


def backend_for(scene, state=None):
    """The backend a scene asks for (its ``backend`` and ``model`` keys), started from ``state`` (default: the
    scene's initial state, engine/initial.py)."""
    if state is None:
        from ..engine.initial import initial_state

        state = initial_state(scene)
    return get_backend(resolve(scene), getattr(scene, "model", "rigid"))(scene, state)
