"""The analysis classes (analysis/base.py) and the text generated from their declarations (analysis/catalogue.py):
parameters validated from one declaration, the same result on arrays as on the file they were written to, and
docs/analysis.md's tables and the CLI help exactly what the declarations generate."""

import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import synthetic as syn
from fiberpipe.analysis import KINDS, AnalysisError, FrameAnalysis, Order, Parameter, trajectory_from_arrays
from fiberpipe.analysis.catalogue import generated_block, help_text, markdown_tables
from fiberpipe.io.reader import open_trajectory

DOCS = Path(__file__).resolve().parents[1] / "docs" / "analysis.md"
BOX = np.array([30.0, 30.0, 30.0])
RP = 3.0
FAST = {"start": 0.0, "block": 1.0}


def test_docs_tables_are_the_generated_ones():
    """docs/analysis.md holds exactly what the declarations generate (rewrite: python3 -m
    fiberpipe.analysis.docs_tables docs/analysis.md)."""
    assert generated_block(DOCS.read_text()) == markdown_tables()


def test_tables_and_help_list_every_declared_parameter():
    tables, help_ = markdown_tables(), help_text()
    for name, cls in KINDS.items():
        assert f"**`{name}`**" in tables and f"  {name}: {cls.description}" in help_
        section = tables.split(f"**`{name}`**", 1)[1].split("**`", 1)[0]
        assert [line.split("`")[1] for line in section.splitlines() if line.startswith("| `")] == list(cls.params)
        for p in cls.parameters:
            assert p.doc and p.doc in section and p.range_text() in section


def test_cli_help_is_generated(capsys):
    from fiberpipe.cli import main

    with pytest.raises(SystemExit):
        main(["analyze", "--help"])
    out = capsys.readouterr().out
    assert help_text().splitlines()[-1].strip() in out and "trace_threshold=0.3" in out


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_defaults_are_valid_values_of_their_own_declaration(kind):
    cls = KINDS[kind]
    assert cls.validate({}) == {p.name: p.default for p in cls.parameters}
    assert cls().values == cls.validate({})


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_each_range_is_enforced_at_its_bounds(kind):
    """Just outside a declared bound: one AnalysisError naming the parameter and the range; on it: accepted
    unless the bound is open."""
    cls = KINDS[kind]
    for p in cls.parameters:
        if p.type.rstrip("?") not in ("int", "float"):
            continue
        step = 1 if p.type.startswith("int") else 1e-9 * max(1.0, abs(p.low or 0.0), abs(p.high or 0.0))
        for bound, outside, open_ in ((p.low, -step, p.low_open), (p.high, step, False)):
            if bound is None:
                continue
            with pytest.raises(AnalysisError, match=re.escape(f"'{p.name}': must be in {p.range_text()}")):
                p.coerce(bound + outside)
            if open_:
                with pytest.raises(AnalysisError, match=p.name):
                    p.coerce(bound)
            else:
                assert p.coerce(bound) == bound


def test_validation_errors_name_the_parameter():
    with pytest.raises(AnalysisError, match=r"'every': must be in \[1, "):
        Order(every=0)
    with pytest.raises(AnalysisError, match="'end': must be above 'start' = 40"):
        Order(end=40.0)
    with pytest.raises(AnalysisError, match="'bogus': not a parameter of analysis 'order'; allowed: \\['block'"):
        Order(bogus=1)
    with pytest.raises(AnalysisError, match="'directions': must be a non-empty subset of 'xyz'"):
        KINDS["diffusion"](directions="yy")
    with pytest.raises(AnalysisError, match="'psi6_solid_min': must be at least 'psi6_smectic_high' = 0.42"):
        KINDS["phase"](psi6_solid_min=0.4)
    assert Parameter("x", "float", 0.0, "doc").range_text() == "finite"


def test_a_parameter_declared_twice_or_an_undeclared_order_is_refused():
    with pytest.raises(TypeError, match="twice"):
        type("Twice", (FrameAnalysis,), {"name": "twice", "parameters": FrameAnalysis.parameters * 2})
    with pytest.raises(TypeError, match="undeclared"):
        type("Loose", (FrameAnalysis,), {"name": "loose", "ordered": (("start", "stop", True),)})


def _frames(rng, frames=8, n=120):
    unw, wrapped = syn.translational_walk(rng, n, frames, 0.25, 0.2, BOX)
    q, p = syn.rotational_walk(rng, n, frames, 0.25, 0.5, substeps=2)
    ts = np.arange(0.0, frames * 0.25, 0.05)
    sigma = rng.normal(size=(ts.size, 6))
    return {"center": wrapped, "orientation": p, "quaternion": q, "unwrapped_center": unw,
            "time": np.arange(frames) * 0.25, "le_offset": 1.3 * np.arange(frames),
            "series": {"time": ts, "stress": sigma, "stress_virial": sigma / 2, "order_S": np.full(ts.size, 0.2)}}  # fmt: skip


@pytest.fixture(scope="module")
def arrays_and_file(tmp_path_factory):
    a = _frames(np.random.default_rng(11))
    path = tmp_path_factory.mktemp("cls") / "t.nc"
    syn.write_trajectory(path, center=a["center"], orientation=a["orientation"], quaternion=a["quaternion"],
                         unwrapped=a["unwrapped_center"], time=a["time"], box=BOX, aspect_ratio=RP,
                         le_offset=a["le_offset"], shear_rate=1.0, peclet=4.0, series=a["series"])  # fmt: skip
    with open_trajectory(path) as traj:
        meta = traj.meta
    traj = trajectory_from_arrays(a["center"], a["orientation"], box=BOX, aspect_ratio=RP, time=a["time"],
                                  le_offset=a["le_offset"], unwrapped_center=a["unwrapped_center"],
                                  quaternion=a["quaternion"], shear_rate=1.0, peclet=4.0,
                                  rotational_diffusivity=meta.rotational_diffusivity,
                                  interaction_cutoff=meta.interaction_cutoff, series=a["series"], name=str(path))  # fmt: skip
    return traj, str(path)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_arrays_give_the_result_of_the_file(arrays_and_file, kind):
    """compute on arrays (trajectory_from_arrays) equals compute on the file written from them, bit for bit."""
    traj, path = arrays_and_file
    params = {"groups": 3} if kind == "diffusion" else {**FAST, **({"r_max": 8.0} if kind in ("pairs", "phase") else {})}
    analysis = KINDS[kind](**params)
    assert analysis.compute(traj) is analysis
    from_arrays = analysis.dataset
    from_file = KINDS[kind](**params).compute(path).dataset
    xr.testing.assert_identical(from_arrays, from_file)
    assert from_file.attrs["analysis"] == kind and from_file.sizes["run"] == 1


def test_the_catalogue_rewrites_the_docs(tmp_path, capsys):
    from fiberpipe.analysis.docs_tables import main

    copy = tmp_path / "analysis.md"
    text = DOCS.read_text()
    copy.write_text(text.replace(generated_block(text), "stale"))
    assert main([str(copy)]) == 0 and "rewritten" in capsys.readouterr().out
    assert copy.read_text() == text
    assert main([str(copy)]) == 0 and "unchanged" in capsys.readouterr().out
