"""The probe kernels of tests/kernels/probes.cu: rigid.cu's device formulas on given inputs, for the parity tests
(tests/test_gpu_backend.py) and validation/gpu_validation.py. They are compiled with rigid.cu's source
(fiberpipe.backends.kernel_source) appended by probes.cu, with the backend's options, and are not part of the
installed package."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fiberpipe.backends.kernel_source import compile_options, kernel_source

KERNELS = Path(__file__).resolve().parent / "kernels"
PROBES = KERNELS / "probes.cu"
TEMPLATED = ("k_test_contact", "k_test_force", "k_test_minimum_image", "k_flops")
"""The templated probes (<T>: the run's real type)."""
PLAIN = ("k_test_philox", "k_test_normals")
"""The extern "C" probes."""
_MODULES: dict = {}


def probe_source() -> str:
    """rigid.cu with its headers inlined, then the probes."""
    return kernel_source("rigid.cu") + "\n" + PROBES.read_text()


def name_expressions(dtype) -> dict[str, str]:
    """Key -> C++ name expression of each templated probe for one real type."""
    ctype = "double" if np.dtype(dtype) == np.float64 else "float"
    return {k: f"fp::{k}<{ctype}>" for k in TEMPLATED}


def load_probes(dtype) -> dict:
    """Name -> cupy RawKernel of every probe for one real type (compiled once per process)."""
    import cupy as cp

    key = np.dtype(dtype).str
    if key not in _MODULES:
        names = name_expressions(dtype)
        mod = cp.RawModule(code=probe_source(), options=compile_options(dtype), name_expressions=list(names.values()))
        fns = {k: mod.get_function(v) for k, v in names.items()}
        fns.update({k: mod.get_function(k) for k in PLAIN})
        _MODULES[key] = fns
    return _MODULES[key]
