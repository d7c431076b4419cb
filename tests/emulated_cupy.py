"""A stand-in ``cupy`` of numpy arrays for running the GPU backends' kernels on the CPU (tests/test_gpu_flexible.py,
tests/test_gpu_flexible_step.py): RawModule compiles the source for the host (-DFP_HOST_EMULATION, nvcc as the host
compiler driver) and calls its loops through ctypes; the launch shape is ignored (an emulated kernel loops over
its items, or its blocks, itself).
"""
from __future__ import annotations

import ctypes
import hashlib
import importlib
import sys
import shutil
import subprocess
import tempfile
import types
from pathlib import Path

import numpy as np
import pytest


_LIBRARIES: dict = {}  # compiled sources of this process, by their text and options
CACHE = Path(tempfile.gettempdir()) / "fiberpipe_emulated_kernels"


def fake_cupy(host_options=()):
    """numpy in cupy's clothes; RawModule compiles the source for the host (with nvcc's ``host_options`` added) and
    calls its loops through ctypes."""
    cp = types.ModuleType("cupy")
    libs = _LIBRARIES

    class RawModule:
        def __init__(self, code, options=()):
            key = hashlib.sha1(repr((code, tuple(options), tuple(host_options), shutil.which("nvcc"))).encode()).hexdigest()[:16]
            if key not in libs:
                built = CACHE / f"{key}.so"  # kept between runs: a build costs ~10 s
                if not built.exists():
                    tmp = Path(tempfile.mkdtemp(prefix="fp_flex_"))
                    (tmp / "k.cu").write_text(code)
                    cmd = [shutil.which("nvcc"), *options, *host_options, "-DFP_HOST_EMULATION", "-Xcompiler", "-fPIC", "-shared", str(tmp / "k.cu"), "-o", str(tmp / "k.so")]
                    res = subprocess.run(cmd, capture_output=True, text=True)
                    if res.returncode != 0:
                        pytest.fail(f"the kernel source does not build for the host:\n{res.stderr}")
                    CACHE.mkdir(parents=True, exist_ok=True)
                    (tmp / "k.so").replace(built)
                libs[key] = ctypes.CDLL(str(built))
            self.lib = libs[key]

        def get_function(self, name):
            fn = getattr(self.lib, name)

            def launch(grid, block, args):
                conv = []
                for a in args:
                    if isinstance(a, np.ndarray):
                        assert a.flags.c_contiguous, name
                        conv.append(ctypes.c_void_p(a.ctypes.data))
                    elif isinstance(a, np.int64):
                        conv.append(ctypes.c_longlong(int(a)))
                    elif isinstance(a, np.int32):
                        conv.append(ctypes.c_int(int(a)))
                    else:
                        assert isinstance(a, np.float64), (name, type(a))
                        conv.append(ctypes.c_double(float(a)))
                fn(*conv)

            return launch

    for name in ("empty", "zeros", "argmin", "count_nonzero", "flatnonzero"):
        setattr(cp, name, getattr(np, name))
    cp.asarray = lambda a, dtype=None: np.array(a, dtype=dtype, copy=True)
    cp.asnumpy = lambda a: np.array(a, copy=True)
    cp.RawModule = RawModule
    cp.cuda = types.SimpleNamespace(runtime=types.SimpleNamespace(getDeviceCount=lambda: 1),
                                    Device=lambda: types.SimpleNamespace(synchronize=lambda: None))  # fmt: skip
    return cp


def emulated_module(monkeypatch, module: str, host_options=()):
    """``module`` (a GPU backend) imported anew over the stub cupy, as a generator for a fixture to yield from: the
    module and cupy_backend are dropped from sys.modules before and after, so the real ones are not mixed in."""
    if shutil.which("nvcc") is None:
        pytest.skip("nvcc is not available")
    monkeypatch.setitem(sys.modules, "cupy", fake_cupy(host_options))
    names = ("fiberpipe.backends.cupy_backend", module)
    for name in names:
        sys.modules.pop(name, None)
    yield importlib.import_module(module)
    for name in names:
        sys.modules.pop(name, None)
