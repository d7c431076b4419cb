import os
import subprocess
import sys

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(20201212)


def require_cuda():
    """cupy with at least one CUDA device, else skip the test."""
    cupy = pytest.importorskip("cupy")
    try:
        if cupy.cuda.runtime.getDeviceCount() < 1:
            pytest.skip("no CUDA device")
    except Exception as exc:  # no driver
        pytest.skip(f"no CUDA device ({exc})")
    return cupy


@pytest.fixture(scope="session")
def cpu():
    """The compiled CPU backend of the rigid model (its engine built once), else skip the test."""
    from fiberpipe.backends import cpu_build

    try:
        cpu_build.load_engine()
    except cpu_build.EngineUnavailable as exc:
        pytest.skip(f"the CPU engine does not build here: {exc}")
    from fiberpipe.backends.cpu_backend import CpuBackend

    return CpuBackend


def run_with_threads(script: str, tmp_path, threads=(1, 2)) -> dict:
    """Run ``script`` (python -c, its first argument an .npy path it saves to) once per OMP_NUM_THREADS in
    ``threads``: {threads: (saved array, stdout words)}."""
    out = {}
    for n in threads:
        path = tmp_path / f"t{n}.npy"
        env = {**os.environ, "OMP_NUM_THREADS": str(n)}
        res = subprocess.run([sys.executable, "-c", script, str(path)], capture_output=True, text=True, env=env)
        assert res.returncode == 0, res.stderr
        out[n] = (np.load(path), res.stdout.split())
    return out
