"""Phase labels from S, g_par and psi6 with the thesis's thresholds (analysis.phase)."""

import numpy as np
import pytest

from fiberpipe.analysis import AnalysisError
import synthetic as syn
from fiberpipe.analysis.hexatic import hexatic_order
from fiberpipe.analysis.order import order_parameters
from fiberpipe.analysis.pairs import pair_distributions
from fiberpipe.analysis.phase import classify_phase

RP = 4.0
SPACING = 2 * (RP + 1)
R = np.arange(0.1, 25.0, 0.2)
FLAT = np.ones_like(R)
LAYERED = 0.02 + 3 * np.exp(-0.5 * ((R % SPACING) / 0.6) ** 2) + 3 * np.exp(-0.5 * ((SPACING - R % SPACING) / 0.6) ** 2)
RIPPLED = 1 + 0.6 * np.cos(2 * np.pi * R / SPACING)


@pytest.mark.parametrize("S, g, psi, label", [
    (0.01, FLAT, 0.0, "isotropic"), (0.3, FLAT, 0.0, "unclassified"), (0.9, FLAT, 0.1, "nematic"),
    (0.9, LAYERED, 0.38, "smectic"), (0.9, LAYERED, 0.79, "solid"), (0.9, RIPPLED, 0.1, "nematic"),
])  # fmt: skip
def test_labels_follow_the_thresholds(S, g, psi, label):
    ds = classify_phase(S, R, g, psi, RP)
    assert str(ds.phase.values) == label
    assert ds.attrs["threshold_S_isotropic_max"] == 0.22 and ds.attrs["reasons"]


def test_evidence_comes_with_the_label():
    ds = classify_phase(0.9, R, RIPPLED, 0.1, RP)
    assert int(ds.coexistence_suspected) == 1 and int(ds.layered) == 0
    assert float(ds.g_par_peak_position) == pytest.approx(SPACING, abs=0.2)
    ds = classify_phase(0.9, R, LAYERED, 0.2, RP)
    assert str(ds.phase.values) == "smectic" and int(ds.psi6_outside_smectic_range) == 1
    with pytest.raises(AnalysisError, match="unknown threshold"):
        classify_phase(0.9, R, LAYERED, 0.2, RP, S_max=1)


def structure(rng, kind):
    if kind == "isotropic":
        box = np.array([50.0, 50.0, 50.0])
        return syn.uniform_positions(rng, 2000, box), syn.unit_vectors(rng, 2000), box
    if kind == "nematic":
        box = np.array([50.0, 50.0, 50.0])
        p = np.array([0.0, 0.0, 1.0]) + 0.15 * rng.normal(size=(2000, 3))
        return syn.uniform_positions(rng, 2000, box), p / np.linalg.norm(p, axis=1, keepdims=True), box
    if kind == "smectic":
        return syn.layered(rng, 5, 300, SPACING, 40.0, jitter=0.4)
    return syn.layered(rng, 5, 0, SPACING, 40.0, jitter=0.2, lattice_a=2.3)


@pytest.mark.parametrize("kind", ["isotropic", "nematic", "smectic", "solid"])
def test_synthetic_structures_are_recognised(rng, kind):
    x, p, box = structure(rng, kind)
    o = order_parameters(p)
    g = pair_distributions(x, box, 0.0, half_length=RP, director=o.director.values, r_max=1.5 * SPACING)
    h = hexatic_order(x, box, 0.0, half_length=RP, director=o.director.values)
    ds = classify_phase(float(o.S[0]), g.r.values, g.g_par.values[0], float(h.psi6_local[0]), RP)
    assert str(ds.phase.values) == kind, ds.attrs["reasons"]
