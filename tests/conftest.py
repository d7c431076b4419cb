import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(20201212)


def random_unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)
