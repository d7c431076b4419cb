"""Array backends behind one interface: ``numpy`` (reference, float64) and ``cupy`` (CUDA RawKernels), for the
rigid model (numpy_backend, cupy_backend) and the flexible one (numpy_flexible, cupy_flexible).

A backend is built from a Scene and an initial State and offers:

* ``advance(target_step)`` -> list[SeriesRecord]: step until ``state.step == target_step``, returning the
  series records of every step k in [start, target) with k % series_every == 0;
* ``observe()`` -> SeriesRecord of the current state (used for the final entry);
* ``state`` -> the current State on the host;
* it raises ``fiberpipe.engine.errors.BlowUp`` (carrying the last good State) on NaN or runaway overlap.
"""
from __future__ import annotations

import importlib

BACKENDS = {
    ("rigid", "numpy"): ("numpy_backend", "NumpyBackend"),
    ("rigid", "cupy"): ("cupy_backend", "CupyBackend"),
    ("flexible", "numpy"): ("numpy_flexible", "NumpyFlexibleBackend"),
    ("flexible", "cupy"): ("cupy_flexible", "CupyFlexibleBackend"),
}
"""(model, backend name) -> (module of this package, class)."""


def get_backend(name: str, model: str = "rigid"):
    """The backend class for a scene's ``backend`` key (and ``model``: 'rigid' or 'flexible')."""
    if (model, name) not in BACKENDS:
        raise ValueError(f"unknown backend {name!r} for model {model!r}; allowed: 'numpy', 'cupy'")
    module, cls = BACKENDS[(model, name)]
    try:
        return getattr(importlib.import_module(f"{__name__}.{module}"), cls)
    except ImportError as exc:  # cupy missing or no GPU
        if name == "numpy":
            raise
        raise RuntimeError(f"backend {name!r} is unavailable here: {exc}") from exc


def backend_for(scene, state=None):
    """The backend a scene asks for (its ``backend`` and ``model`` keys), started from ``state`` (default: the
    scene's initial state, engine/initial.py)."""
    if state is None:
        from ..engine.initial import initial_state

        state = initial_state(scene)
    return get_backend(scene.backend, getattr(scene, "model", "rigid"))(scene, state)
