"""fiberpipe.cost's flocculation surcharge of linked-fiber steps: its ramp along a run, what it applies to, and a
measured run of the thesis's chapter-4 scene against it."""
from __future__ import annotations

import math

import pytest

from fiberpipe.cost import FLOCCULATION, flocculation_geometry, flocculation_seconds, simulation_seconds, step_cost

TABLE = FLOCCULATION[0]
RAMP = TABLE.ramp_strain
PHI = TABLE.volume_fractions[0]
A_N = TABLE.attractions[1]
THESIS = {"model": "flexible", "aspect_ratio": 75, "segments": 5, "cutoffs": {"friction": 0.33, "normal": 0.66},
          "interaction": {"f_rep": 150, "a_rep": 20, "a_att": 35, "overlap_cap": 1.85}, "n_fibers": 1280,
          "volume_fraction": PHI, "friction": 15.0, "attraction": A_N, "shear_rate": 1.0, "dt": 1e-4,
          "protocol": {"kind": "none"}, "backend": "cpu", "precision": "float64"}


def test_the_table_is_the_thesis_chapter4_geometry_on_the_cpu_engine():
    assert TABLE.backend == "cpu" and TABLE.geometry == flocculation_geometry(THESIS) and TABLE.fibers == 1280
    (a, b), (c, d) = TABLE.saturated_s
    assert 0 < a < b and 0 < c < d and b < d  # attraction and density both make a step dearer (measured)
    assert TABLE.saturated_at(*TABLE.volume_fractions[:1], 0.0) == a and TABLE.saturated_at(1.0, 1e3) == d  # clamped
    mid = TABLE.saturated_at(sum(TABLE.volume_fractions) / 2, A_N / 2)
    assert mid == pytest.approx((a + b + c + d) / 4)


def test_the_surcharge_ramps_with_strain_and_stays_at_rest():
    s_sat = TABLE.saturated_at(PHI, A_N)
    # sheared for one ramp strain: the mean of 1 - exp(-x) over [0, 1] is exp(-1)
    assert flocculation_seconds({**THESIS, "t_end": RAMP}, "cpu") == pytest.approx(s_sat * math.exp(-1), rel=1e-4)
    # a long run is saturated
    assert flocculation_seconds({**THESIS, "t_end": 1e4 * RAMP}, "cpu") == pytest.approx(s_sat, rel=2e-4)
    # sheared for T, then at rest for T: the contacts stay as the shear left them
    T = 2 * RAMP
    rest = {**THESIS, "t_end": 2 * T, "protocol": {"kind": "none", "rest_from": T}}
    sheared_part = T - RAMP * (1 - math.exp(-T / RAMP))
    expected = s_sat * (sheared_part + T * (1 - math.exp(-T / RAMP))) / (2 * T)
    assert flocculation_seconds(rest, "cpu") == pytest.approx(expected, rel=1e-3)


def test_a_denser_suspension_saturates_sooner_in_proportion_to_phi():
    dense = {**THESIS, "volume_fraction": 2 * PHI, "t_end": RAMP / 2}
    assert flocculation_seconds(dense, "cpu") == pytest.approx(TABLE.saturated_at(2 * PHI, A_N) * math.exp(-1), rel=1e-4)


def test_drying_makes_a_run_dearer_than_never_drying():
    dried = {**THESIS, "t_end": 1756, "protocol": {"kind": "dry_rehydrate", "t": [100, 378, 678, 956, 1256, 1756],
                                                   "alpha": 0.9995, "beta": 0.9995, "ratio": 4}}
    never = {**THESIS, "t_end": 1756, "protocol": {"kind": "none", "rest_from": 1256}}
    assert flocculation_seconds(never, "cpu") < flocculation_seconds(dried, "cpu") < TABLE.saturated_at(4 * PHI, A_N)


def test_no_surcharge_without_friction_or_a_measurement():
    run = {**THESIS, "t_end": 100}
    assert flocculation_seconds({**run, "friction": 0.0}, "cpu") == 0.0  # mu = 0: nothing to solve
    assert flocculation_seconds(run, "numpy") == 0.0 and flocculation_seconds(run, "cupy") == 0.0
    assert flocculation_seconds({**run, "aspect_ratio": 20}, "cpu") == 0.0  # another geometry
    # a batch averages its replicas
    batch = {**run, "friction": [0.0, 15.0, 15.0], "attraction": A_N}
    assert flocculation_seconds(batch, "cpu") == pytest.approx(2 / 3 * flocculation_seconds(run, "cpu"))


def test_simulation_seconds_adds_the_surcharge_to_the_dilute_step():
    run = {**THESIS, "t_end": 50}
    n = 1280 * 5
    dilute = step_cost("cpu", "flexible", "float64", False).seconds_per_step(n, PHI)
    steps = round(50 / 1e-4)
    assert simulation_seconds(run) == pytest.approx(steps * (dilute + n * flocculation_seconds(run, "cpu")))
    assert simulation_seconds({**run, "friction": 0.0}) == pytest.approx(steps * dilute)


@pytest.mark.slow
def test_a_flocculating_run_costs_what_the_surcharge_says(tmp_path):
    """The thesis's scene (1280 x 5 segments) sheared from a random start to strain 3 with mu = 15, A_N = 50 and
    with mu = 0, A_N = 0, one thread each on the CPU engine: the measured ratio of their stepping times is the
    estimate's within 25 % (without the surcharge the estimate says 1; measured here 1.50 against 1.38)."""
    import os
    import subprocess

    import yaml

    from fiberpipe.simulation import parse_log_line

    seconds = {}
    for mu, a_n in ((15.0, A_N), (0.0, 0.0)):
        scene = {**THESIS, "friction": mu, "attraction": a_n, "t_end": 3.0, "max_overlap": 2.0, "seed": 1,
                 "output": {"every": 1.0, "series_every": 1000}}
        path = tmp_path / f"mu{mu:g}.yaml"
        path.write_text(yaml.safe_dump(scene))
        out = subprocess.run(["fiberpipe", "simulate", str(path), "-o", str(tmp_path / f"mu{mu:g}.nc")], check=True,
                             capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        run = parse_log_line(out.stdout + out.stderr)
        seconds[mu] = (run["wall_seconds"], simulation_seconds(scene))
    measured = seconds[15.0][0] / seconds[0.0][0]
    estimated = seconds[15.0][1] / seconds[0.0][1]
    assert measured > 1.15, seconds  # the run flocculates: without friction it would not cost more
    assert estimated == pytest.approx(measured, rel=0.25), seconds
