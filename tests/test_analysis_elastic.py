"""Stored elastic energy (Eq. 4.11) and contact-separation histograms (analysis.elastic)."""

import numpy as np
import pytest

from fiberpipe import space
from fiberpipe.analysis import AnalysisError
from fiberpipe.analysis.elastic import contact_separations, elastic_energy


def test_energy_has_the_half_on_both_terms():
    theta = np.array([[[0.7, 0.6, 0.5]], [[0.6, 0.6, 0.6]]])  # (frame, fiber, joint)
    phi = np.array([[[0.1, 0.0, -0.1]], [[0.0, 0.0, 0.0]]])
    ds = elastic_energy(theta, phi, k_b=2.0, k_t=3.0, theta_eq=0.6, phi_eq=0.0)
    expected = 0.5 * 2.0 * (0.1**2 + 0.1**2) + 0.5 * 3.0 * (0.1**2 + 0.1**2)
    assert float(ds.energy[0, 0]) == pytest.approx(expected)
    assert float(ds.energy[1, 0]) == pytest.approx(0.0)  # at equilibrium
    assert float(ds.mean_energy[0]) == pytest.approx(expected)
    assert float(ds.bending_energy[0, 0]) == pytest.approx(0.5 * 2.0 * 0.02)
    with pytest.raises(AnalysisError):
        elastic_energy(theta, phi[..., :2], k_b=1.0, k_t=1.0)


@pytest.mark.parametrize("offset", [0.0, 4.4])
def test_separation_histogram_of_crossed_fibers(offset):
    box = np.array([30.0, 30.0, 30.0])
    # crossed fibers stacked across the (sheared) z face with centre-line gap 2.3: h = 0.3
    a = np.array([1.0, 0.0, 15.0 - 1.15])
    b = np.array([1.0 - offset, 0.0, -15.0 + 1.15])
    x = space.minimum_image(np.array([a, b, [0.0, 10.0, 0.0]]), box, offset)
    p = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    ds = contact_separations(x, p, box, offset, half_length=4.0, h_max=0.66, bins=66, h_min=0.0)
    assert float(ds.n_close_pairs[0]) == 1
    assert float(ds.min_h[0]) == pytest.approx(0.3)
    k = int(np.argmax(ds.h_histogram.values[0]))
    assert ds.h.values[k] == pytest.approx(0.305)
