"""Pair distribution functions (analysis.pairs) against ideal-gas and layered configurations."""

import numpy as np
import pytest

from fiberpipe.analysis import AnalysisError
import synthetic as syn
from fiberpipe.analysis.pairs import pair_distributions


def expected_pairs_per_bin(ds, n, volume, frames):
    """Expected unordered pair counts per bin for an ideal gas: g's statistical error is 1/sqrt(count)."""
    edges = np.append(ds.r.values - 0.5 * ds.attrs["dr"], ds.attrs["r_max"])
    dens = 0.5 * n * (n - 1) / volume * frames
    R, T = ds.attrs["disc_radius"], ds.attrs["slab_thickness"]
    return {
        "g": dens * 4 / 3 * np.pi * np.diff(edges**3),
        "g_par": dens * 2 * np.pi * R * R * np.diff(edges),
        "g_perp": dens * np.pi * np.diff(edges**2) * T,
    }


@pytest.mark.parametrize("offset", [0.0, 7.3])
def test_ideal_gas_gives_one_within_statistical_error(rng, offset):
    box = np.array([40.0, 44.0, 42.0])
    n, frames = 1500, 6
    x = np.stack([syn.uniform_positions(rng, n, box) for _ in range(frames)])
    p = syn.unit_vectors(rng, frames * n).reshape(frames, n, 3)
    ds = pair_distributions(x, box, offset, half_length=4.0, orientation=p, r_max=15.0, dr=0.5)
    counts = expected_pairs_per_bin(ds, n, np.prod(box), frames)
    for name in ("g", "g_par", "g_perp"):
        g = ds[name].values.mean(axis=0)
        z = (g - 1.0) * np.sqrt(counts[name])
        assert np.all(np.abs(z) < 4.5), name
        assert 0.5 < np.mean(z * z) < 1.7, name  # reduced chi-square of Poisson-like counts


def test_subsample_is_unbiased(rng):
    box = np.array([40.0, 40.0, 40.0])
    x = np.stack([syn.uniform_positions(rng, 3000, box) for _ in range(4)])
    ds = pair_distributions(x, box, 0.0, half_length=4.0, r_max=12.0, dr=1.0, max_fibers=1000)
    counts = expected_pairs_per_bin(ds, 1000, np.prod(box), 4)["g"]
    z = (ds.g.values.mean(axis=0) - 1.0) * np.sqrt(counts)
    assert np.all(np.abs(z) < 4.5) and ds.attrs["fibers_per_frame"] == 1000


def test_smectic_layers_give_g_par_peaks_one_spacing_apart(rng):
    rp = 4.0
    spacing = 2 * rp + 2.0  # L + D
    x, p, box = syn.layered(rng, n_layers=6, per_layer=400, spacing=spacing, width=50.0, jitter=0.4)
    ds = pair_distributions(x, box, 0.0, half_length=rp, orientation=p, r_max=2.2 * spacing, dr=0.25)
    r, g = ds.r.values, ds.g_par.values[0]
    first = np.argmax(np.where((r > 0.5 * spacing) & (r < 1.5 * spacing), g, -1))
    second = np.argmax(np.where((r > 1.5 * spacing) & (r < 2.2 * spacing), g, -1))
    assert r[first] == pytest.approx(spacing, abs=0.5)
    assert r[second] - r[first] == pytest.approx(spacing, abs=0.5)
    assert g[0] > 3.0 and g[first] > 3.0
    assert g[np.argmin(np.abs(r - 0.5 * spacing))] < 0.05  # empty between layers
    # in-layer (g_perp) density of random positions is uniform: g_perp ~ spacing / slab at large r
    far = ds.r.values > 5.0
    assert np.mean(ds.g_perp.values[0, far]) == pytest.approx(spacing / rp, rel=0.05)


def test_range_beyond_half_box_is_refused(rng):
    box = np.array([30.0, 30.0, 30.0])
    x = syn.uniform_positions(rng, 100, box)
    with pytest.raises(AnalysisError, match="r_max"):
        pair_distributions(x, box, 0.0, half_length=3.0, r_max=14.9)  # hypot(14.9, r_p) > 15
