"""Array backends behind one interface: ``numpy`` (reference, float64), ``cupy`` (CUDA RawKernels) and ``cpu``
(the same kernels' per-fiber / per-segment bodies compiled for the host), for the rigid model (numpy_backend,
cupy_backend, cpu_backend) and the flexible one (numpy_flexible, cupy_flexible, cpu_flexible). Which backend a scene runs on,
``auto`` included, is its model's decision (fiberpipe.models: ``Model.backend``, ``Model.resolve``,
``backend_for``); this package never imports the models.

A backend is built from a Scene and an initial State and offers:

* ``advance(target_step)`` -> list[SeriesRecord]: step until ``state.step == target_step``, returning the
  series records of every step k in [start, target) with k % series_every == 0;
* ``observe()`` -> SeriesRecord of the current state (used for the final entry);
* ``state`` -> the current State on the host;
* it raises ``fiberpipe.engine.errors.BlowUp`` (carrying the last good State) on NaN or runaway overlap.
"""
