"""Intensity of segregation (analysis.segregation, Eqs. 2.142-2.143)."""

import numpy as np
import pytest

from fiberpipe.analysis import AnalysisError
from fiberpipe.analysis.segregation import bin_counts, intensity_of_segregation, local_volume_fraction
from fiberpipe.scene import fiber_volume

RP = 4.0
BOX = np.array([60.0, 60.0, 60.0])  # 10 bins of 6 b = 1.5 r_p per side


def test_uniform_lattice_has_zero_segregation():
    c = (np.arange(10) + 0.5) * 6.0 - 30.0
    x = np.stack(np.meshgrid(c, c, c, indexing="ij"), axis=-1).reshape(-1, 3)
    ds = intensity_of_segregation(x, BOX, bin_side=1.5 * RP, aspect_ratio=RP)
    assert ds.intensity.values[0] == pytest.approx(0.0, abs=1e-20)
    assert ds.phi.values[0] == pytest.approx(1000 * fiber_volume(RP) / 60.0**3)


def test_everything_in_one_bin_gives_the_analytic_value(rng):
    x = rng.uniform(0.1, 5.9, size=(300, 3))  # all inside the bin [0, 6)^3
    ds = intensity_of_segregation(x, BOX, bin_side=1.5 * RP, aspect_ratio=RP)
    phi, n_bin = 300 * fiber_volume(RP) / 60.0**3, 1000
    assert ds.intensity.values[0] == pytest.approx(phi * (n_bin - 1) / (1 - phi), rel=1e-12)


def test_random_positions_give_the_poisson_value(rng):
    v = 7.0
    x = np.stack([rng.uniform(-30, 30, size=(20000, 3)) for _ in range(5)])
    ds = intensity_of_segregation(x, BOX, bin_side=6.0, segment_volume=v)
    phi = 20000 * v / 60.0**3
    # counts per bin are multinomial: var(Phi_loc) = (v/V_bin)^2 * n (1 - 1/N_bin) with n = 20 per bin
    expected = (v / 216.0) ** 2 * 20.0 * (1 - 1e-3) / (phi * (1 - phi))
    assert ds.intensity.values.mean() == pytest.approx(expected, rel=0.05)


def test_bins_tile_the_box_and_conserve_volume(rng):
    box = np.array([50.0, 61.0, 40.0])
    nb = bin_counts(box, 6.0)
    np.testing.assert_array_equal(nb, [8, 10, 7])
    x = (rng.random((500, 3)) - 0.5) * box
    loc = local_volume_fraction(x, box, 6.0, 2.5)
    assert loc.mean() == pytest.approx(500 * 2.5 / np.prod(box))
    with pytest.raises(AnalysisError, match="bin_side"):
        bin_counts(box, 0.0)
