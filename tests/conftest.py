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
