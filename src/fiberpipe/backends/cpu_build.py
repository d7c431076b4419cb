"""Build the CPU engine (kernels/host_engine.cpp with rigid.cu, physics.cuh, philox.cuh, inertial.cuh) once and cache it.

The shared library is compiled with the host's C++ compiler (``$CXX``, else g++, c++ or clang++) with OpenMP
(without it, serially, if the compiler has none) and kept in ``$FIBERPIPE_CACHE``, else
``$XDG_CACHE_HOME/fiberpipe``, else ``~/.cache/fiberpipe``, under a name that hashes the sources, the flags
and the compiler's version, so an edited kernel or another compiler builds anew and concurrent runs (the
workflow's jobs) share one build (written to a temporary file, then renamed). No -march=native: the cache may
be shared between machines, and float64 parity needs no fused multiply-add (-ffp-contract=off).
``$FIBERPIPE_CXXFLAGS`` adds flags (part of the hash).

Threads: OpenMP's defaults (``OMP_NUM_THREADS``, else all cores), with ``OMP_WAIT_POLICY=passive`` unless the user
sets a wait policy: a thread that spins at a barrier while the machine is shared (another run, another user)
makes a step up to 30x slower than one thread (docs/cpu.md); on free cores passive waiting costs a few
microseconds a step.
"""
from __future__ import annotations

import ctypes
import hashlib
import importlib.resources
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

SOURCES = ("host_engine.cpp", "rigid.cu", "physics.cuh", "philox.cuh", "inertial.cuh")
BASE_FLAGS = ("-std=c++17", "-O3", "-ffp-contract=off", "-fno-strict-aliasing", "-fPIC", "-shared")
OPENMP_FLAGS = ("-fopenmp",)
REAL_SUFFIX = {"float64": "d", "float32": "f"}

_LOADED: dict = {}


class EngineUnavailable(RuntimeError):
    """The CPU engine cannot be built or loaded here (no compiler, or the build failed)."""


def cache_dir() -> Path:
    if os.environ.get("FIBERPIPE_CACHE"):
        return Path(os.environ["FIBERPIPE_CACHE"])
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(root) / "fiberpipe"


def find_compiler() -> str | None:
    for name in (os.environ.get("CXX"), "g++", "c++", "clang++"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _kernels() -> Path:
    return Path(str(importlib.resources.files("fiberpipe").joinpath("kernels")))


def _digest(compiler: str, flags, sources=SOURCES) -> str:
    h = hashlib.sha256()
    for name in sources:
        h.update((_kernels() / name).read_bytes())
    h.update(" ".join(flags).encode())
    try:
        h.update(subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=30).stdout.encode())
    except (OSError, subprocess.SubprocessError) as exc:
        raise EngineUnavailable(f"the C++ compiler {compiler} does not run ({exc})") from exc
    return h.hexdigest()[:16]


def _compile(compiler: str, flags, target: Path, main: str = SOURCES[0]) -> str:
    """Compile into ``target`` (atomically); returns the compiler's error text, empty on success."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=target.stem + ".", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        return f"cannot write to the cache {target.parent} ({exc}); set FIBERPIPE_CACHE"
    os.close(fd)
    cmd = [compiler, *flags, str(_kernels() / main), "-o", tmp]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.SubprocessError) as exc:
        os.unlink(tmp)
        return str(exc)
    if res.returncode != 0:
        os.unlink(tmp)
        return res.stderr.strip() or f"{compiler} exited with {res.returncode}"
    os.replace(tmp, target)
    return ""


def library_path(compiler: str | None = None, sources=SOURCES, stem: str = "fiberpipe_cpu") -> Path:
    """The cached engine library of ``sources`` (the first is compiled, the rest are what it includes), built
    first if it is missing. Raises EngineUnavailable."""
    compiler = compiler or find_compiler()
    if compiler is None:
        raise EngineUnavailable("no C++ compiler found ($CXX, g++, c++, clang++)")
    errors = []
    extra = tuple(shlex.split(os.environ.get("FIBERPIPE_CXXFLAGS", "")))
    for flags in (BASE_FLAGS + OPENMP_FLAGS + extra, BASE_FLAGS + extra):  # without OpenMP the engine runs on one core
        target = cache_dir() / f"{stem}_{_digest(compiler, flags, sources)}.so"
        if target.exists():
            return target
        err = _compile(compiler, flags, target, sources[0])
        if not err:
            return target
        errors.append(err.splitlines()[-1] if err else "")
    raise EngineUnavailable(f"the CPU engine does not build with {compiler}: {errors[0]}")


def _declare(lib, s: str) -> None:
    p, i, ll, ull = ctypes.c_void_p, ctypes.c_int, ctypes.c_longlong, ctypes.c_ulonglong
    getattr(lib, f"fpe_create_{s}").argtypes = [i, i, p, p, p, i, i, i, i, p, p, p, p, p, p, p]
    getattr(lib, f"fpe_create_{s}").restype = p
    getattr(lib, f"fpe_destroy_{s}").argtypes = [p]
    getattr(lib, f"fpe_destroy_{s}").restype = None
    getattr(lib, f"fpe_reset_{s}").argtypes = [p]
    getattr(lib, f"fpe_reset_{s}").restype = ull
    getattr(lib, f"fpe_observe_{s}").argtypes = [p, ll, i, p]
    getattr(lib, f"fpe_observe_{s}").restype = None
    getattr(lib, f"fpe_advance_{s}").argtypes = [p, ll, i, ll, p, ll, p]
    getattr(lib, f"fpe_advance_{s}").restype = None
    getattr(lib, f"fpe_lists_{s}").argtypes = [p, p, p, i]
    getattr(lib, f"fpe_lists_{s}").restype = None
    getattr(lib, f"fpe_inertial_{s}").argtypes = [p, p, p]
    getattr(lib, f"fpe_inertial_{s}").restype = None


def load_library(sources=SOURCES, stem: str = "fiberpipe_cpu") -> ctypes.CDLL:
    """The library of ``sources`` (built and cached on first use, loaded once per process). Raises EngineUnavailable."""
    if stem not in _LOADED:
        path = library_path(sources=sources, stem=stem)
        if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
            os.environ["OMP_WAIT_POLICY"] = "passive"  # read by the OpenMP runtime when the library loads
        try:
            _LOADED[stem] = ctypes.CDLL(str(path))
        except OSError as exc:
            raise EngineUnavailable(f"the CPU engine {path} does not load ({exc})") from exc
    return _LOADED[stem]


def load_engine() -> ctypes.CDLL:
    """The rigid engine library (built and cached on first use, loaded once per process). Raises EngineUnavailable."""
    if "lib" not in _LOADED:
        lib = load_library()
        for s in REAL_SUFFIX.values():
            _declare(lib, s)
        lib.fpe_threads.restype = ctypes.c_int
        _LOADED["lib"] = lib
    return _LOADED["lib"]
