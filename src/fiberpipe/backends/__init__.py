"""Array backends behind one interface: ``numpy`` (reference, float64) and ``cupy`` (CUDA RawKernels).

A backend is built from a Scene and an initial State and offers:

* ``advance(target_step)`` -> list[SeriesRecord]: step until ``state.step == target_step``, returning the
  series records of every step k in [start, target) with k % series_every == 0;
* ``observe()`` -> SeriesRecord of the current state (used for the final entry);
* ``state`` -> the current State on the host;
* it raises ``fiberpipe.engine.errors.BlowUp`` (carrying the last good State) on NaN or runaway overlap.
"""
from __future__ import annotations


def get_backend(name: str, model: str = "rigid"):
    """The backend class for a scene's ``backend`` key (and ``model``: 'rigid' or 'flexible')."""
    if model == "flexible":
        if name != "numpy":
            raise ValueError(f"the flexible model has only the 'numpy' backend, got {name!r}")
        from .numpy_flexible import NumpyFlexibleBackend

        return NumpyFlexibleBackend
    if name == "numpy":
        from .numpy_backend import NumpyBackend

        return NumpyBackend
    if name == "cupy":
        try:
            from .cupy_backend import CupyBackend
        except ImportError as exc:  # cupy missing or no GPU
            raise RuntimeError(f"backend 'cupy' is unavailable here: {exc}") from exc
        return CupyBackend
    raise ValueError(f"unknown backend {name!r}; allowed: 'numpy', 'cupy'")
