"""Scene validation: each bad value gives one clear error naming the key and the allowed range."""
import math

import pytest

from fiberpipe.scene import ConfigError, fiber_volume, load_scene

GOOD = {"aspect_ratio": 5.0, "n_fibers": 200, "volume_fraction": 0.1}


@pytest.mark.parametrize(
    "change, key",
    [
        ({"volume_fraction": 1.2}, "volume_fraction"),
        ({"volume_fraction": -0.1}, "volume_fraction"),
        ({"n_fibers": 0}, "n_fibers"),
        ({"n_fibers": 2.5}, "n_fibers"),
        ({"aspect_ratio": 1.0}, "aspect_ratio"),
        ({"dt": 0}, "dt"),
        ({"dt": "fast"}, "dt"),
        ({"peclet": -1}, "peclet"),
        ({"brownian": "yes"}, "brownian"),
        ({"output": {"every": 1.5e-5}, "dt": 1e-5}, "output.every"),
        ({"interaction": {"a_rep": 0}}, "interaction.a_rep"),
        ({"interaction": {"stiffness": 3}}, "interaction.stiffness"),
        ({"colour": "red"}, "colour"),
        ({"model": "elastic"}, "model"),
        ({"backend": "opencl"}, "backend"),
        ({"precision": "float32"}, "precision"),
        ({"init": "somewhere"}, "init"),
        ({"box": [10, 10]}, "box"),
        ({"peclet": [1.0, 2.0]}, "peclet"),
        ({"replicas": 2, "peclet": [1e-3, 1.0]}, "peclet"),
        ({"t_end": 1e-9}, "t_end"),
        ({"stress": "slender"}, "stress"),
        ({"noise": "heun"}, "noise"),
    ],
)
def test_bad_values_name_their_key(change, key):
    with pytest.raises(ConfigError) as info:
        load_scene({**GOOD, **change})
    assert info.value.key == key
    assert f"'{key}'" in str(info.value)


def test_small_box_needs_override():
    with pytest.raises(ConfigError, match="3 L"):
        load_scene({**GOOD, "n_fibers": 20})
    with pytest.warns(UserWarning, match="allow_small_box"):
        load_scene({**GOOD, "n_fibers": 55, "neighbour": {"skin": 0.5}, "allow_small_box": True})


def test_volume_fraction_includes_n_fibers_and_caps():
    sc = load_scene(GOOD)
    assert sc.volume_fraction == pytest.approx(0.1)
    assert sc.volume == pytest.approx(200 * (2 * math.pi * 5 + 4 * math.pi / 3) / 0.1)
    assert fiber_volume(5) == pytest.approx(math.pi * 10 + 4 / 3 * math.pi)


def test_time_scales_and_noise_amplitudes():
    slow = load_scene({**GOOD, "peclet": 1e-3})
    fast = load_scene({**GOOD, "peclet": 10.0})
    quiet = load_scene({**GOOD, "peclet": 1.0, "brownian": False})
    assert slow.time_scale == "rotational_diffusion" and slow.shear_rates == (1e-3,) and slow.rotational_diffusivities == (1.0,)
    assert fast.time_scale == "shear" and fast.shear_rates == (1.0,) and fast.rotational_diffusivities == (0.1,)
    assert quiet.rotational_diffusivities == (0.0,) and quiet.torque_noise_amplitudes() == (0.0,)
    yc, rp, dt = slow.resistance.Y_C, slow.aspect_ratio, slow.dt
    # Eqs. 2.81-2.82 for t_s = 1/D_R
    assert slow.force_noise_amplitudes()[0] == pytest.approx(math.sqrt(8 * rp**2 * yc / (3 * dt)))
    assert slow.torque_noise_amplitudes()[0] == pytest.approx(math.sqrt(2 * yc / dt))
    assert fast.torque_noise_amplitudes()[0] == pytest.approx(math.sqrt(2 * yc * 0.1 / dt))


def test_yaml_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_scene(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    with pytest.raises(ConfigError, match="YAML"):
        load_scene(bad)


def test_stress_form_noise_scheme_and_both_volume_fractions():
    sc = load_scene(GOOD)
    assert (sc.stress, sc.noise) == ("thesis", "ab2")  # the thesis's, for reproduction
    sp = load_scene({**GOOD, "stress": "spheroid", "noise": "euler"})
    assert (sp.stress, sp.noise) == ("spheroid", "euler")
    # the equivalent spheroid (semi-axes l = r_p b, l/r_e) against the spherocylinder: (4/3) r_p^3/r_e^2 / (2 r_p + 4/3)
    r_e = 0.7 * 5.0
    ratio = (4.0 / 3.0) * 5.0**3 / r_e**2 / (2.0 * 5.0 + 4.0 / 3.0)
    assert sp.hydrodynamic_volume_fraction == pytest.approx(sp.volume_fraction * ratio)
