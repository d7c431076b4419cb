"""The analysis runner and its command line (analysis.runner) on small synthetic trajectory files."""

import argparse
import os

import numpy as np
import pytest
import xarray as xr
import yaml

from fiberpipe import __version__
from fiberpipe.analysis import AnalysisError
import synthetic as syn
from fiberpipe.analysis.runner import KINDS, UnknownKindError, add_cli, parse_rest, run
from fiberpipe.io.reader import TrajectoryError

BOX = np.array([40.0, 40.0, 40.0])
RP = 3.0
FAST = {"start": 0.0, "block": 1.0}


def make_file(path, rng, frames=12, n=150, shear_rate=0.0, peclet=0.0):
    dt = 0.25
    unw, wrapped = syn.translational_walk(rng, n, frames, dt, 0.2, BOX)
    q, p = syn.rotational_walk(rng, n, frames, dt, 0.5, substeps=2)
    t = np.arange(frames) * dt
    ts = np.arange(0.0, frames * dt, 0.05)
    sigma = rng.normal(size=(ts.size, 6))
    sigma[:, 2] += 1.5
    syn.write_trajectory(path, center=wrapped, orientation=p, quaternion=q, unwrapped=unw, time=t, box=BOX,
                         aspect_ratio=RP, le_offset=1.7, shear_rate=shear_rate, peclet=peclet, time_unit="t_s = 1/shear_rate",
                         series={"time": ts, "stress": sigma, "stress_virial": sigma / 2, "stress_stresslet": sigma / 2,
                                 "order_S": np.full(ts.size, 0.1)})  # fmt: skip
    return str(path)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    rng = np.random.default_rng(7)
    d = tmp_path_factory.mktemp("traj")
    return [make_file(d / f"r{k}.nc", rng, shear_rate=1.0, peclet=10.0) for k in range(2)]


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_kind_writes_a_self_describing_file(tmp_path, files, kind):
    out = str(tmp_path / f"{kind}.nc")
    params = {} if kind == "diffusion" else dict(FAST)
    ds = run(kind, files, out, **params)
    assert os.path.exists(out) and not os.path.exists(out + ".tmp")
    with xr.open_dataset(out) as back:
        assert back.attrs["analysis"] == kind and back.attrs["programVersion"] == __version__
        assert back.attrs["inputs"].split("\n") == files
        assert yaml.safe_load(back.attrs["params"])["chunk"] == KINDS[kind].params["chunk"].default
        assert back.sizes["run"] == 2
        assert set(back.data_vars) == set(ds.data_vars)
        summarised = [name for name in KINDS[kind].summary if name in back]
        assert len(summarised) == len(KINDS[kind].summary) - (kind == "stress")  # no Brownian part in these files
        for name in summarised:
            assert f"{name}_mean" in back and f"{name}_seed_ci95" in back


def test_chunking_does_not_change_the_result(tmp_path, files):
    a = run("clusters", files[:1], str(tmp_path / "a.nc"), chunk=5, **FAST)
    b = run("clusters", files[:1], str(tmp_path / "b.nc"), chunk=100, **FAST)
    np.testing.assert_array_equal(a.label.values, b.label.values)
    np.testing.assert_allclose(a.largest_size.values, b.largest_size.values)
    c = run("order", files[:1], str(tmp_path / "c.nc"), chunk=3, every=2, **FAST)
    assert c.sizes["frame"] == 6 and list(c.frame.values) == [0, 2, 4, 6, 8, 10]


def test_stress_uses_the_file_attributes(tmp_path, files):
    ds = run("stress", files, str(tmp_path / "s.nc"), **FAST)
    assert float(ds.rotational_diffusivity[0]) == pytest.approx(0.1)  # t_s = 1/shear rate: D_R* = 1/Pe
    np.testing.assert_allclose(ds.N1_per_DR.values, 10.0 * ds.N1.values)  # N/(eta0 D_R) = N* Pe
    assert abs(float(ds.eta_r_mean) - 2.5) < 4 * float(ds.eta_r_ci95)


def test_unknown_kind_names_the_allowed_ones(tmp_path, files):
    with pytest.raises(UnknownKindError, match="allowed: \\['clusters'"):
        run("nope", files, str(tmp_path / "x.nc"))


def test_bad_parameters_name_the_key(tmp_path, files):
    out = str(tmp_path / "x.nc")
    with pytest.raises(AnalysisError, match="'bogus'.*allowed: \\["):
        run("order", files, out, bogus=1)
    with pytest.raises(AnalysisError, match="'dr': must be a float"):
        run("pairs", files, out, dr="abc")
    with pytest.raises(AnalysisError, match=r"'every': must be in \[1, "):
        run("order", files, out, every=0)
    with pytest.raises(AnalysisError, match="'start'"):
        run("order", files, out)  # the thesis's start t = 40 is beyond these 3 t_s
    with pytest.raises(AnalysisError, match="'r_max'"):
        run("pairs", files, out, r_max=25.0, **FAST)
    with pytest.raises(TrajectoryError, match="file not found"):
        run("order", [out + ".missing"], out)
    assert not os.path.exists(out) and not os.path.exists(out + ".tmp")


def test_cli(tmp_path, files, capsys):
    parser = argparse.ArgumentParser(prog="fiberpipe")
    add_cli(parser.add_subparsers(dest="command"))
    out = str(tmp_path / "cli.nc")
    args = parser.parse_args(["analyze", "pairs", *files, "-o", out, "--start", "0", "--block=1", "--r-max", "10",
                              "--max_fibers", "null"])  # fmt: skip
    assert args.handler(args) == 0
    assert "written to" in capsys.readouterr().out
    with xr.open_dataset(out) as ds:
        assert yaml.safe_load(ds.attrs["params"])["r_max"] == 10.0
    args = parser.parse_args(["analyze", "order", files[0]])
    with pytest.raises(AnalysisError, match="-o OUT.nc"):
        args.handler(args)


def test_fiberpipe_command_line(tmp_path, files, capsys):
    cli = pytest.importorskip("fiberpipe.cli")
    out = str(tmp_path / "main.nc")
    assert cli.main(["analyze", "segregation", files[0], "-o", out, "--start", "0", "--block", "1"]) == 0
    assert os.path.exists(out)
    assert cli.main(["analyze", "nope", files[0], "-o", out]) == 2
    err = capsys.readouterr().err
    assert "unknown analysis kind 'nope'; allowed: [" in err and "Traceback" not in err


def test_parse_rest_converts_values_with_yaml():
    trajs, out, params = parse_rest(
        ["a.nc", "b.nc", "-o", "o.nc", "--directions", "y", "--groups", "4", "--fit_end=2.5"]
    )
    assert trajs == ["a.nc", "b.nc"] and out == "o.nc"
    assert params == {"directions": "y", "groups": 4, "fit_end": 2.5}
    with pytest.raises(AnalysisError, match="needs a value"):
        parse_rest(["a.nc", "--groups"])


def test_files_from_the_trajectory_writer(tmp_path):
    writer_mod = pytest.importorskip("fiberpipe.io.trajectory")
    from fiberpipe.physics import quaternion
    from fiberpipe.scene import load_scene

    scene = load_scene({"n_fibers": 50, "aspect_ratio": 5, "volume_fraction": 0.05, "dt": 1e-3, "t_end": 0.01,
                        "peclet": 5.0, "output": {"every": 0.002, "series_every": 2}})  # fmt: skip
    rng = np.random.default_rng(3)
    path = tmp_path / "w.nc"
    writer = writer_mod.TrajectoryWriter(path, scene, replica=0)
    box = np.array(scene.box)
    for k in range(6):
        c = (rng.random((50, 3)) - 0.5) * box
        q = quaternion.from_axis(rng.normal(size=(50, 3)))
        writer.write_frame(k, step=2 * k, time=0.002 * k, center=c, unwrapped_center=c, orientation=quaternion.axis(q),
                           quaternion=q, strain=0.002 * k, le_offset=0.3 * k, box=box)  # fmt: skip
    for k in range(4):  # the last two series entries stay unwritten
        s = rng.normal(size=6)
        writer.write_series(k, step=2 * k, time=0.002 * k, stress=s, stress_virial=s, stress_stresslet=0 * s,
                            stress_brownian=0 * s, order_S=0.1, max_overlap=0.0, contacts=0)  # fmt: skip
    writer.finalize()
    o = run("order", [str(path)], str(tmp_path / "o.nc"), start=0.0, block=0.004)
    assert o.sizes["frame"] == 6 and np.all(o.S.values < 0.5)
    s = run("stress", [str(path)], str(tmp_path / "s.nc"), start=0.0, block=0.004)
    assert s.sizes["series"] == 4  # only written entries
    assert float(s.rotational_diffusivity[0]) == pytest.approx(1 / 5.0)  # t_s = 1/shear rate: D_R* = 1/Pe
