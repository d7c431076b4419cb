"""Fuzzing of every user input (issue 14): generated scene mappings, scene file bytes and analysis arguments
through the command line, in-process. Whatever the input: exit code 0, 2 or 3, never a traceback, at most one
error line, and the input files unchanged. Deterministic (derandomized) so that CI sees the same cases.

A scene that validates and is small is also run for real (a handful of steps), so the run path is fuzzed too.
"""
from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fiberpipe.analysis.runner import KINDS
from fiberpipe.cli import main as cli_main
from fiberpipe.simulation import run
from fiberpipe.scene import DEFAULTS, FLEXIBLE_DEFAULTS, ConfigError, load_scene

BASE = {"aspect_ratio": 5.0, "n_fibers": 8, "volume_fraction": 0.008, "dt": 1e-4, "t_end": 0.001,
        "output": {"every": 0.0005, "series_every": 5}, "seed": 5}  # fmt: skip
"""A valid tiny scene (10 steps of 8 fibers) that the generated mappings change."""
RUN_LIMIT = 2000
"""Fiber-steps x replicas of a generated scene that is also run for real (a few tenths of a second)."""

FUZZ = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])  # fmt: skip

SPECIAL_TEXT = ["1e9", "1e-5", "nan", "-inf", ".inf", "random", "lattice", "hexagonal", "x.nc", "", "numpy", "cupy",
                "float32", "flexible", "rigid", "null", "dry_rehydrate", "none"]  # fmt: skip
scalars = (st.none() | st.booleans() | st.integers(-(10**15), 10**15) | st.integers(0, 40)
           | st.floats(allow_nan=True, allow_infinity=True) | st.floats(1e-6, 10.0)
           | st.sampled_from(SPECIAL_TEXT) | st.text(max_size=6))  # fmt: skip
SCENE_KEYS = sorted(set(DEFAULTS) | set(FLEXIBLE_DEFAULTS) | {"bogus", "interaction.f_rep", "output.every"})
SUB_KEYS = ["every", "series_every", "f_rep", "a_rep", "f_att", "a_att", "cutoff", "skin", "normal", "friction",
            "kind", "t", "alpha", "beta", "ratio", "box_every", "rest_from", "bogus", 1]  # fmt: skip
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=6)
                      | st.dictionaries(st.sampled_from(SUB_KEYS), inner, max_size=3), max_leaves=8)  # fmt: skip


def digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_cli(capsys, argv) -> int:
    code = cli_main([str(a) for a in argv])
    captured = capsys.readouterr()
    err = captured.err
    assert "Traceback" not in err and "Traceback" not in captured.out, err
    errors = [line for line in err.splitlines()
              if line.startswith(("fiberpipe: error", "fiberpipe: invalid", "fiberpipe: run stopped", "fiberpipe: internal"))]  # fmt: skip
    assert len(errors) <= 1, err
    assert code in (0, 2, 3), (code, err)
    return code


def small_enough(cfg: dict) -> bool:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = load_scene(cfg)
    except (ConfigError, ValueError):
        return False
    rows = sc.n_fibers * getattr(sc, "segments", 1)
    return rows * sc.n_steps * sc.replicas <= RUN_LIMIT and sc.backend == "numpy"


@FUZZ
@given(changes=st.dictionaries(st.sampled_from(SCENE_KEYS), values, max_size=3))
def test_generated_scene_mappings(tmp_path_factory, capsys, changes):
    d = tmp_path_factory.mktemp("scene")
    cfg = {**BASE, **changes}
    if cfg.get("model") == "flexible":  # keep the flexible variants near a valid scene too
        cfg = {**{k: v for k, v in cfg.items() if k in FLEXIBLE_DEFAULTS}, "aspect_ratio": 12.0, "segments": 3}
        cfg.update({k: v for k, v in changes.items() if k in FLEXIBLE_DEFAULTS or k == "bogus"})
    for key in [k for k in cfg if "." in k]:  # dotted names: the value goes into the sub-mapping
        section, sub = key.split(".")
        value = cfg.pop(key)
        if isinstance(cfg.get(section), dict):
            cfg[section] = {**cfg[section], sub: value}
    scene = d / "s.yaml"
    scene.write_text(yaml.safe_dump(cfg, allow_unicode=True))
    before = digest(scene)
    out = d / "t.nc"
    code = check_cli(capsys, ["simulate", scene, "-o", out, "--dry-run"])
    assert digest(scene) == before and not out.exists()
    if code == 0 and small_enough(cfg):
        assert check_cli(capsys, ["simulate", scene, "-o", out]) in (0, 2, 3)
        assert digest(scene) == before


plausible = st.fixed_dictionaries({}, optional={
    "n_fibers": st.integers(6, 12), "dt": st.sampled_from([1e-5, 5e-5, 1e-4, 2.5e-4]),
    "t_end": st.sampled_from([1e-4, 5e-4, 1e-3]), "peclet": st.sampled_from([0.0, 1e-3, 1.0, 100.0]),
    "brownian": st.booleans(), "init": st.sampled_from(["random", "lattice", "hexagonal"]),
    "mass": st.sampled_from([0.0, 0.01, 1.0]), "replicas": st.integers(1, 2), "allow_small_box": st.booleans(),
    "volume_fraction": st.sampled_from([0.001, 0.004, 0.008, 0.3]), "max_overlap": st.sampled_from([0.1, 0.6, 2.0]),
    "interaction": st.fixed_dictionaries({}, optional={"f_rep": st.sampled_from([0.0, 150.0, 1e4]),
                                                       "a_rep": st.sampled_from([5.0, 20.0]),
                                                       "f_att": st.sampled_from([0.0, 10.0]),
                                                       "cutoff": st.sampled_from([0.1, 0.66, 2.0])}),
    "output": st.fixed_dictionaries({"every": st.sampled_from([1e-4, 5e-4, 3e-4]), "series_every": st.integers(1, 7)}),
})  # fmt: skip


@settings(FUZZ, max_examples=40)  # these run: fewer cases keep the suite fast
@given(changes=plausible)
def test_plausible_scenes_run_or_fail_cleanly(tmp_path_factory, capsys, changes):
    """Values near a valid scene: most validate and run; a blow-up is exit 3, never a traceback."""
    d = tmp_path_factory.mktemp("plausible")
    cfg = {**BASE, **changes}
    scene = d / "s.yaml"
    scene.write_text(yaml.safe_dump(cfg))
    before = digest(scene)
    if small_enough(cfg):
        check_cli(capsys, ["simulate", scene, "-o", d / "t.nc"])
    else:
        check_cli(capsys, ["simulate", scene, "-o", d / "t.nc", "--dry-run"])
    assert digest(scene) == before


@FUZZ
@given(data=st.one_of(st.binary(max_size=120), st.text(max_size=120).map(str.encode),
                      st.sampled_from([b"a: 1\na: 2\n", b"[1, 2]", b"- a\n- b", b"42", b"null", b"{", b"\xff\xfe",
                                       b"a: !!python/object:os.system x", b"&a [*a]", b"a: {b: 1, b: 2}"])))  # fmt: skip
def test_generated_scene_file_bytes(tmp_path_factory, capsys, data):
    d = tmp_path_factory.mktemp("bytes")
    scene = d / "s.yaml"
    scene.write_bytes(data)
    check_cli(capsys, ["simulate", scene, "-o", d / "t.nc", "--dry-run"])
    assert scene.read_bytes() == data


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory):
    """A finished tiny rigid run to analyse (8 fibers, 3 frames)."""
    path = tmp_path_factory.mktemp("traj") / "t.nc"
    run(load_scene(BASE), path)
    return path


PARAM_NAMES = sorted({name for kind in KINDS.values() for name in kind.params} | {"bogus"})
TOKENS = ["0", "-1", "1", "3", "0.5", "1e9", "1e-300", "null", "abc", "[1, 2]", "{a: 1}", "true", "nan", ".inf",
          "y", "xyz", "xx", "", "1e-4", "0.0005"]  # fmt: skip


@FUZZ
@given(kind=st.sampled_from(sorted(KINDS) + ["bogus"]), data=st.data(),
       flags=st.lists(st.sampled_from(["--allow-partial", "--overwrite"]), max_size=2, unique=True))  # fmt: skip
def test_generated_analysis_arguments(tmp_path_factory, capsys, trajectory, kind, data, flags):
    d = tmp_path_factory.mktemp("analysis")
    before = digest(trajectory)
    spec = KINDS[kind].params if kind in KINDS else {}
    names = st.sampled_from(sorted(spec)) if spec and data.draw(st.integers(0, 4)) else st.sampled_from(PARAM_NAMES)
    params = data.draw(st.dictionaries(names, st.sampled_from(TOKENS), max_size=3))
    window = {k: v for k, v in (("start", "0"), ("block", "0.0005"), ("groups", "2")) if k in spec}  # fits the short run
    tokens = [t for name, value in {**window, **params}.items() for t in (f"--{name}", value)]
    check_cli(capsys, ["analyze", kind, trajectory, "-o", d / "o.nc", *tokens, *flags])
    assert digest(trajectory) == before


def test_the_fuzzed_space_reaches_success_and_failure(tmp_path, capsys, trajectory):
    """The generators are not vacuous: the base scene runs, a fuzzed-looking bad one fails with 2."""
    scene = tmp_path / "s.yaml"
    scene.write_text(yaml.safe_dump(BASE))
    assert check_cli(capsys, ["simulate", scene, "-o", tmp_path / "t.nc"]) == 0
    scene.write_text(yaml.safe_dump({**BASE, "interaction": [1, 2, 3]}))
    assert check_cli(capsys, ["simulate", scene, "-o", tmp_path / "u.nc"]) == 2
    assert check_cli(capsys, ["analyze", "order", trajectory, "-o", tmp_path / "o.nc", "--start", "0",
                              "--block", "0.0005"]) == 0  # fmt: skip


@FUZZ
@given(fraction=st.floats(0.0, 1.0), partial=st.booleans())
def test_truncated_trajectories_are_refused_or_read_partially(tmp_path_factory, capsys, trajectory, fraction, partial):
    """A copy cut at any length: refused (2), or with --allow-partial analysed from the frames fully on disk (0),
    never analysed as if complete."""
    d = tmp_path_factory.mktemp("cut")
    data = trajectory.read_bytes()
    cut = d / "cut.nc"
    cut.write_bytes(data[: int(fraction * len(data))])
    args = ["analyze", "order", cut, "-o", d / "o.nc", "--start", "0", "--block", "0.0005"]
    code = check_cli(capsys, args + (["--allow-partial"] if partial else []))
    if len(cut.read_bytes()) < len(data):
        assert code == 2 or (partial and code == 0)


@pytest.mark.parametrize("size", [0, 1, 3, 4, 5])
def test_a_file_cut_inside_its_magic_number_is_refused(tmp_path, capsys, trajectory, size):
    """Found by the truncation fuzz above: a copy cut to 3 bytes ('CDF' without its version byte) was an internal
    error (IndexError in the header check) instead of the input error of every other cut."""
    cut = tmp_path / "cut.nc"
    cut.write_bytes(trajectory.read_bytes()[:size])
    assert check_cli(capsys, ["analyze", "order", cut, "-o", tmp_path / "o.nc", "--start", "0", "--block", "0.0005"]) == 2
