"""The ``model: flexible`` scene: each bad value names its key; derived constants (Eqs. 2.64-2.65, Ch. 4)."""
import math

import pytest

from fiberpipe.scene import ConfigError, FlexibleScene, Scene, load_scene

GOOD = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "n_fibers": 40, "volume_fraction": 0.003}
DR = {"kind": "dry_rehydrate", "t": [100, 378, 678, 956, 1256, 1756], "alpha": 0.9995, "beta": 0.9995, "ratio": 4}


@pytest.mark.parametrize(
    "change, key",
    [
        ({"segments": 1}, "segments"),
        ({"segments": 2.5}, "segments"),
        ({"aspect_ratio": 7.0}, "aspect_ratio"),  # r_ps = 1.4 < 1.5
        ({"bend_angle": -0.1}, "bend_angle"),
        ({"bend_angle": 2.0}, "bend_angle"),
        ({"bend_angle": 1.5}, "bend_angle"),  # five segments close a ring: the shape overlaps itself
        ({"twist_angle": 4.0}, "twist_angle"),
        ({"stiffness": 0}, "stiffness"),
        ({"friction": -1}, "friction"),
        ({"attraction": "strong"}, "attraction"),
        ({"cutoffs": {"friction": 0.8}}, "cutoffs.friction"),
        ({"cutoffs": {"normal": 0}}, "cutoffs.normal"),
        ({"cutoffs": {"tangential": 0.1}}, "cutoffs.tangential"),
        ({"interaction": {"f_att": 3}}, "interaction.f_att"),
        ({"interaction": {"a_rep": 0}}, "interaction.a_rep"),
        ({"peclet": 1.0}, "peclet"),
        ({"brownian": True}, "brownian"),
        ({"shear_rate": -1}, "shear_rate"),
        ({"backend": "cuda"}, "backend"),
        ({"backend": "cupy", "precision": "float32"}, "precision"),
        ({"init": "lattice"}, "init"),
        ({"protocol": {"kind": "soak"}}, "protocol.kind"),
        ({"protocol": {"kind": "none", "t": [1, 2]}}, "protocol.t"),
        ({"protocol": {"kind": "none", "rest_from": -1}}, "protocol.rest_from"),
        ({"protocol": {**DR, "t": [1, 2, 3]}}, "protocol.t"),
        ({"protocol": {**DR, "t": [100, 300, 678, 956, 1256, 1756]}}, "protocol.t"),  # t2 too early for alpha
        ({"protocol": {**DR, "t": [100, 378, 678, 900, 1256, 1756]}}, "protocol.t"),  # t4 too early for beta
        ({"protocol": {**DR, "t": [100, 378, 378, 200, 1256, 1756]}}, "protocol.t"),  # decreasing
        ({"protocol": {**DR, "alpha": 1.0}}, "protocol.alpha"),
        ({"protocol": {**DR, "ratio": 1.0}}, "protocol.ratio"),
        ({"protocol": {**DR, "box_every": 1.5e-4}}, "protocol.box_every"),
        ({"protocol": DR, "t_end": 2000.0}, "t_end"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_values_name_their_key(change, key):
    with pytest.raises(ConfigError) as info:
        load_scene({**GOOD, **change})
    assert info.value.key == key
    assert f"'{key}'" in str(info.value)


def test_derived_constants_of_the_chapter_4_scene():
    sc = load_scene({"model": "flexible"})  # the defaults are Ch. 4's: 1280 fibers, r_p = 75, 5 segments, Phi = 0.003
    assert isinstance(sc, FlexibleScene) and sc.model == "flexible" and not sc.brownian
    assert sc.segment_aspect_ratio == 15.0 and sc.n_segments == 6400
    assert sc.bending_constant == pytest.approx(9.947, abs=1e-3)  # docs/thesis_code.md, Sec. 1.1: k_b* = 9.95
    assert sc.twisting_constant == pytest.approx(0.67 * sc.bending_constant)
    assert sc.resistance.X_A == pytest.approx(0.259853, abs=1e-6)  # of a segment, r_e = 10.5 (docs/thesis_code.md, Sec. 1.6)
    assert sc.resistance.Y_C == pytest.approx(0.131105, abs=1e-6)
    assert sc.volume_fraction == pytest.approx(0.003)
    assert sc.box[0] == pytest.approx((1280 * (2 * math.pi * 75 + 4 * math.pi / 3) / 0.003) ** (1 / 3))
    assert sc.box[0] / sc.fiber_length == pytest.approx(3.92, abs=0.01)  # "initially 4L"
    assert sc.friction_cutoff == 0.33 and sc.normal_cutoff == 0.66 and sc.contact_gap == 2.66
    assert sc.protocol.kind == "none" and sc.shear_rates == (1.0,) and sc.peclet[0] == math.inf


def test_dry_rehydrate_scene_checks_the_densest_box():
    sc = load_scene({"model": "flexible", "protocol": DR, "t_end": 1756.0})
    assert sc.protocol.times == (100, 378, 678, 956, 1256, 1756)
    assert sc.config["protocol"]["box_every"] == 0.1
    densest = sc.box[0] * sc.protocol.box_scale(500.0)
    assert densest == pytest.approx(sc.box[0] / 4 ** (1 / 3)) and densest > 2.3 * sc.fiber_length
    with pytest.raises(ConfigError, match="2.3 L"):
        load_scene({"model": "flexible", "protocol": {**DR, "ratio": 6.0, "t": [100, 500, 678, 1100, 1256, 1756]}, "t_end": 1756.0})


def test_rigid_scenes_are_untouched():
    sc = load_scene({"aspect_ratio": 5.0, "n_fibers": 200, "volume_fraction": 0.1})
    assert isinstance(sc, Scene) and not hasattr(sc, "segments")
    with pytest.raises(ConfigError) as info:
        load_scene({"aspect_ratio": 5.0, "n_fibers": 200, "volume_fraction": 0.1, "model": "elastic"})
    assert info.value.key == "model" and "'flexible'" in str(info.value)
