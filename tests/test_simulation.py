"""Runs end to end: outputs, exact resume, blow-up diagnostics, and the in-run stress of a known state."""
import math

import netCDF4
import numpy as np
import pytest
import xarray as xr

from fiberpipe.cli import main as cli_main
from fiberpipe.engine.errors import BlowUp
from fiberpipe.simulation import run
from fiberpipe.io.trajectory import series
from fiberpipe.scene import load_scene

SMALL = {"aspect_ratio": 5.0, "n_fibers": 120, "volume_fraction": 0.1, "peclet": 2.0, "dt": 1e-5, "t_end": 0.004,
         "output": {"every": 0.001, "series_every": 50}, "seed": 11}


def test_run_writes_complete_trajectory(tmp_path):
    out = tmp_path / "traj.nc"
    summary = run(load_scene(SMALL), out)
    assert out.exists() and not (tmp_path / "traj.nc.part").exists() and not (tmp_path / "traj.nc.ckpt.npz").exists()
    ds = xr.open_dataset(out, decode_times=False)
    assert ds.sizes["frame"] == 5 and ds.sizes["fiber"] == 120
    assert ds.attrs["complete"] == "true"
    assert list(ds["step"].values) == [0, 100, 200, 300, 400]
    s = series(out)
    assert s.sizes["series_time"] == 400 // 50 + 1
    assert np.all(np.isfinite(s["series_stress"].values))
    assert summary.steps == 400


class Crash(Exception):
    pass


@pytest.mark.parametrize("forms", [{}, {"stress": "spheroid", "noise": "euler"}])
def test_resume_equals_uninterrupted(tmp_path, forms):
    scene = load_scene({**SMALL, **forms})
    ref = tmp_path / "ref.nc"
    run(scene, ref)

    out = tmp_path / "crash.nc"

    def crash_after_two_frames(step, total):
        if step >= 200:
            raise Crash

    with pytest.raises(Crash):
        run(scene, out, progress=crash_after_two_frames)
    assert not out.exists() and (tmp_path / "crash.nc.ckpt.npz").exists()
    run(scene, out, resume=True)
    with netCDF4.Dataset(ref) as a, netCDF4.Dataset(out) as b:
        for name in ("center", "quaternion", "unwrapped_center", "le_offset", "series_stress", "series_order_S"):
            assert np.array_equal(np.asarray(a[name][:]), np.asarray(b[name][:])), name


def test_blow_up_stops_with_diagnostic_and_keeps_last_good_frame(tmp_path):
    cfg = {**SMALL, "dt": 2e-3, "t_end": 2.0, "n_fibers": 300, "volume_fraction": 0.1, "peclet": 1.0, "output": {"every": 0.02, "series_every": 5}}
    out = tmp_path / "bad.nc"
    with pytest.raises(BlowUp) as info:
        run(load_scene(cfg), out)
    msg = str(info.value)
    assert "time step" in msg and "fibers" in msg and "last good frame" in msg
    assert not out.exists()
    failed = tmp_path / "bad.failed.nc"
    ds = xr.open_dataset(failed, decode_times=False)
    last = int(ds["step"].values[-1])
    assert last == info.value.step - 1 or last <= info.value.step
    assert np.all(np.isfinite(ds["center"].values[-1]))


def test_cli_reports_bad_config_without_traceback(tmp_path, capsys):
    scene = tmp_path / "bad.yaml"
    scene.write_text("aspect_ratio: 5\nn_fibers: 100\nvolume_fraction: 1.5\n")
    code = cli_main(["simulate", str(scene), "-o", str(tmp_path / "x.nc")])
    err = capsys.readouterr().err
    assert code == 2
    assert "volume_fraction" in err and "Traceback" not in err


def test_cli_blow_up_exit_code(tmp_path, capsys):
    import yaml

    scene = tmp_path / "bad.yaml"
    scene.write_text(yaml.safe_dump({**SMALL, "dt": 2e-3, "t_end": 2.0, "n_fibers": 300, "volume_fraction": 0.1, "peclet": 1.0, "output": {"every": 0.02, "series_every": 5}}))
    code = cli_main(["simulate", str(scene), "-o", str(tmp_path / "x.nc")])
    assert code == 3
    assert "runaway overlap" in capsys.readouterr().err


def test_in_run_stresslet_of_single_fiber_in_shear(tmp_path):
    """p = e_x, no noise: p_dot = -(1 - lambda)/2 e_z, so the bracket of Eq. 2.131 has xz = (1 - lambda)/2."""
    from fiberpipe.backends.numpy_backend import NumpyBackend
    from fiberpipe.engine.state import State
    from fiberpipe.physics import quaternion

    sc = load_scene({"aspect_ratio": 10.0, "n_fibers": 1, "box": [100.0, 100.0, 100.0], "peclet": 1.0, "brownian": False,
                     "dt": 1e-4, "t_end": 1.0, "output": {"every": 0.01, "series_every": 1}})
    st = State.fresh(np.zeros((1, 1, 3)), quaternion.from_axis(np.array([[1.0, 0.0, 0.0]]))[None], np.array([sc.box]))
    rec = NumpyBackend(sc, st).observe()[0]
    lam = sc.resistance.jeffery_shape_factor
    rp = sc.aspect_ratio
    expected = 4 * math.pi * rp**3 / (3 * math.log(2 * rp) * sc.volume) * 0.5 * (1 - lam)
    assert rec.stress_stresslet[2] == pytest.approx(expected, rel=1e-12)
    assert np.allclose(rec.stress_virial, 0) and np.allclose(rec.stress_brownian, 0)
    assert rec.stress[2] == pytest.approx(expected)


def test_brownian_stress_of_aligned_fibers():
    """sigma_B = 3 n kT (<pp> - delta/3): for p = e_x, xx = 2 n kT and yy = zz = -n kT."""
    from fiberpipe.physics.stress import brownian_stress

    p = np.tile([1.0, 0.0, 0.0], (10, 1))
    s = brownian_stress(p, 5.0, 0.2, 1.0, 1000.0)
    nkT = 10 / 1000.0 * 8 * math.pi * 5.0**3 * 0.2
    assert s[0, 0] == pytest.approx(2 * nkT) and s[1, 1] == pytest.approx(-nkT) and s[0, 1] == 0
