"""Issue 14's concrete cases: files are checked, outputs never destroy data, every error is one line with exit code
2 (input) or 3 (run stopped), and a stopped run keeps its checkpoint and last complete frame (docs/trajectory.md,
"Guarantees")."""
from __future__ import annotations

import errno
import hashlib
import os
import signal
from pathlib import Path
from types import SimpleNamespace

import netCDF4
import numpy as np
import pytest
import yaml

from fiberpipe.cli import main as cli_main
from fiberpipe.config_yaml import parse_text, YamlInputError
from fiberpipe.engine.errors import RunStopped
from fiberpipe.engine.state import State
from fiberpipe.simulation import run
from fiberpipe.io import checkpoint as ckpt
from fiberpipe.io.reader import TrajectoryError, open_trajectory
from fiberpipe.scene import load_scene

TINY = {"aspect_ratio": 5.0, "n_fibers": 10, "volume_fraction": 0.01, "dt": 1e-4, "t_end": 0.002,
        "output": {"every": 0.0005, "series_every": 5}, "seed": 3}  # fmt: skip
"""20 steps of 10 fibers, 5 frames: a run of ~0.1 s."""


def digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def cli(capsys, *argv) -> tuple[int, str]:
    """Run the CLI in-process; returns (exit code, stderr) and checks the error contract: no traceback and at
    most one error line."""
    code = cli_main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith(("fiberpipe: error", "fiberpipe: invalid",
                                                                      "fiberpipe: run stopped", "fiberpipe: internal"))]  # fmt: skip
    assert len(errors) <= 1, err
    assert code in (0, 2, 3), (code, err)
    return code, err


def write_scene(path, cfg) -> Path:
    path = Path(path)
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished tiny run: (scene file, trajectory)."""
    d = tmp_path_factory.mktemp("run")
    scene = write_scene(d / "s.yaml", TINY)
    run(load_scene(scene), d / "t.nc")
    return scene, d / "t.nc"


# ---- the reader ------------------------------------------------------------------------------------------
def test_reader_metadata_is_explicit_and_typed(finished):
    _, traj = finished
    sc = load_scene(TINY)
    with open_trajectory(traj) as t:
        m = t.meta
        assert m.complete and m.n_frames == m.n_frames_stored == 5 and m.model == "rigid"
        assert m.rotational_diffusivity == sc.rotational_diffusivities[0] and m.interaction_cutoff == 0.66
        assert m.dt == sc.dt and m.n_steps == 20 and m.frame_every_steps == 5 and m.n_rows == 10


def test_truncated_file_is_refused_and_partial_read_says_how_many(finished, tmp_path, capsys):
    _, traj = finished
    data = traj.read_bytes()
    half = tmp_path / "half.nc"
    half.write_bytes(data[: len(data) * 3 // 4])
    with pytest.raises(TrajectoryError, match="truncated"):
        open_trajectory(half)
    with pytest.warns(UserWarning, match=r"using \d of its 5 frames"):
        with open_trajectory(half, allow_partial=True) as t:
            n = t.meta.n_frames
            assert 0 < n < 5
            with netCDF4.Dataset(traj) as full:  # the frames it hands out are the file's, not zeros
                np.testing.assert_array_equal(t.frame(-1, ["orientation"])["orientation"], full["orientation"][n - 1])
    before = digest(half)
    code, err = cli(capsys, "analyze", "order", half, "-o", tmp_path / "o.nc", "--start", 0, "--block", 1e-4)
    assert code == 2 and "truncated" in err and str(half) in err
    code, err = cli(capsys, "analyze", "order", half, "-o", tmp_path / "o.nc", "--start", 0, "--block", 1e-4, "--allow-partial")
    assert code == 0 and "frames" in err
    assert digest(half) == before


def test_unfinished_and_foreign_files(finished, tmp_path):
    _, traj = finished
    part = tmp_path / "x.nc.part"
    part.write_bytes(traj.read_bytes())
    with netCDF4.Dataset(part, "a") as ds:
        ds.setncattr("complete", "false")
    with pytest.raises(TrajectoryError, match="not a complete trajectory.*--allow-partial"):
        open_trajectory(part)
    with netCDF4.Dataset(part, "a") as ds:  # a frame the writer never reached: fill values
        ds["orientation"][4] = netCDF4.default_fillvals["f8"]
    with pytest.warns(UserWarning, match="using 4 of its 5 frames"):
        assert open_trajectory(part, allow_partial=True).meta.n_frames == 4
    foreign = tmp_path / "foreign.nc"
    with netCDF4.Dataset(foreign, "w") as ds:
        ds.createDimension("x", 3)
        ds.createVariable("x", "f8", ("x",))
    with pytest.raises(TrajectoryError, match="not a fiberpipe trajectory"):
        open_trajectory(foreign)
    text = tmp_path / "text.nc"
    text.write_text("hello")
    with pytest.raises(TrajectoryError, match="not a.*netCDF"):
        open_trajectory(text)
    with pytest.raises(TrajectoryError, match="not a regular file"):
        open_trajectory(tmp_path)


def test_nan_coordinates_are_named(finished, tmp_path, capsys):
    _, traj = finished
    bad = tmp_path / "nan.nc"
    bad.write_bytes(traj.read_bytes())
    with netCDF4.Dataset(bad, "a") as ds:
        o = ds["orientation"][2]
        o[0, 0] = np.nan
        ds["orientation"][2] = o
    code, err = cli(capsys, "analyze", "order", bad, "-o", tmp_path / "o.nc", "--start", 0, "--block", 1e-4)
    assert code == 2 and "'orientation'" in err and "frame 2" in err


def test_analyze_inputs_and_outputs(finished, tmp_path, capsys):
    _, traj = finished
    before = digest(traj)
    assert cli(capsys, "analyze", "order", traj, "-o", traj)[0] == 2  # -o is the input
    code, err = cli(capsys, "analyze", "order", traj, "-o", tmp_path)
    assert code == 2 and "directory" in err
    header = tmp_path / "header.nc"
    header.write_bytes(traj.read_bytes()[:2000])
    code, err = cli(capsys, "analyze", "order", header, "-o", tmp_path / "o.nc")
    assert code == 2 and str(header) in err
    code, err = cli(capsys, "analyze", "order", tmp_path / "missing.nc", "-o", tmp_path / "o.nc")
    assert code == 2 and "file not found" in err
    out = tmp_path / "o.nc"
    assert cli(capsys, "analyze", "order", traj, "-o", out, "--start", 0, "--block", 1e-4)[0] == 0
    assert cli(capsys, "analyze", "order", traj, "-o", out, "--start", "0", "--block", "1e-4")[0] == 0  # replaces its own output
    other = tmp_path / "other.nc"
    other.write_bytes(traj.read_bytes())  # a trajectory is never replaced by an analysis without --overwrite
    code, err = cli(capsys, "analyze", "order", traj, "-o", other)
    assert code == 2 and "--overwrite" in err and digest(other) == before
    code, err = cli(capsys, "analyze", "order", traj, "-o", out, "--start", "1e9")  # 1e9 is a number
    assert code == 2 and "'start'" in err and "must be a float" not in err
    assert digest(traj) == before


# ---- scenes ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, needle", [
    ("", "empty"),
    ("{}", "empty"),
    ("[1, 2]", "mapping"),
    ("aspect_ratio: 5\naspect_ratio: 6\n", "duplicate key 'aspect_ratio'"),
    ("interaction: null\n", "'interaction': must be a mapping"),
    ("interaction: [1, 2, 3]\n", "'interaction': must be a mapping"),
    ("neighbour: [2.0]\n", "'neighbour': must be a mapping"),
    ("output: 0.0005\n", "'output': must be a mapping"),
    ("n_fibers: 1e12\n", "'n_fibers': must be in"),
    ("replicas: 1e9\n", "'replicas': must be in"),
    ("n_fibers: .inf\n", "'n_fibers': must be finite"),
    ("1: 2\n", "keys must be text"),
    ("output: {1: 2}\n", "keys must be text"),
    ("model: flexible\naspect_ratio: 75\nprotocol: {kind: [1]}\n", "protocol.kind"),
    ("title: [1]\n", "'title'"),
    ("init: nowhere.nc\n", "config key 'init'"),
])  # fmt: skip
def test_bad_scene_files_are_one_line_input_errors(tmp_path, capsys, text, needle):
    scene = tmp_path / "s.yaml"
    base = "" if text in ("", "{}", "[1, 2]") or text.startswith(("aspect", "1:")) else yaml.safe_dump(
        {k: v for k, v in TINY.items() if k not in yaml.safe_load(text)})  # fmt: skip
    scene.write_text(base + text)
    before = digest(scene)
    code, err = cli(capsys, "simulate", scene, "-o", tmp_path / "t.nc")
    assert code == 2 and needle in err, err
    assert digest(scene) == before and not (tmp_path / "t.nc").exists()


def test_yaml_numbers_in_any_spelling():
    assert parse_text("a: 1e9\nb: 1E-5\nc: 2.5e3\nd: 10") == {"a": 1e9, "b": 1e-5, "c": 2500.0, "d": 10}
    assert isinstance(parse_text("d: 10")["d"], int)
    with pytest.raises(YamlInputError, match="line 2.*duplicate key 'a'"):
        parse_text("a: 1\na: 2", "s.yaml")


def test_binary_and_directory_scenes(tmp_path, capsys):
    binary = tmp_path / "s.yaml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    code, err = cli(capsys, "simulate", binary, "-o", tmp_path / "t.nc")
    assert code == 2 and str(binary) in err and "binary" in err
    latin = tmp_path / "l.yaml"
    latin.write_bytes("title: caf\xe9\n".encode("latin-1"))
    code, err = cli(capsys, "simulate", latin, "-o", tmp_path / "t.nc")
    assert code == 2 and "UTF-8" in err and str(latin) in err
    code, err = cli(capsys, "simulate", tmp_path, "-o", tmp_path / "t.nc")
    assert code == 2 and "directory" in err


def test_init_from_a_foreign_or_truncated_file_names_the_key(finished, tmp_path, capsys):
    _, traj = finished
    foreign = tmp_path / "foreign.nc"
    with netCDF4.Dataset(foreign, "w") as ds:
        ds.createDimension("x", 3)
    half = tmp_path / "half.nc"
    half.write_bytes(traj.read_bytes()[: traj.stat().st_size // 2])
    for init, needle in ((foreign, "not a fiberpipe trajectory"), (half, "truncated")):
        scene = write_scene(tmp_path / "s.yaml", {**TINY, "init": str(init)})
        code, err = cli(capsys, "simulate", scene, "-o", tmp_path / "t.nc")
        assert code == 2 and "config key 'init'" in err and needle in err, err
    scene = write_scene(tmp_path / "s.yaml", {**TINY, "init": str(traj)})  # a good one starts from its last frame
    assert cli(capsys, "simulate", scene, "-o", tmp_path / "t.nc")[0] == 0


# ---- outputs ---------------------------------------------------------------------------------------------
def test_simulate_outputs_never_destroy_data(finished, tmp_path, capsys):
    scene, _ = finished
    before = digest(scene)
    for out, needle in ((scene, "also an input"), (tmp_path, "directory"), ("", "empty file name"),
                        ("/dev/null", "not a regular file")):  # fmt: skip
        code, err = cli(capsys, "simulate", scene, "-o", out)
        assert code == 2 and needle in err, err
    assert digest(scene) == before
    out = tmp_path / "t.nc"
    assert cli(capsys, "simulate", scene, "-o", out)[0] == 0
    first = digest(out)
    code, err = cli(capsys, "simulate", scene, "-o", out)  # a complete output is kept
    assert code == 2 and "complete" in err and digest(out) == first
    code, out_text = cli_main(["simulate", str(scene), "-o", str(out), "--resume"]), capsys.readouterr().out
    assert code == 0 and "nothing to do" in out_text and digest(out) == first
    assert cli(capsys, "simulate", scene, "-o", out, "--overwrite")[0] == 0
    assert digest(out) == first  # the same scene gives the same bits
    foreign = tmp_path / "notes.nc"
    foreign.write_text("my notes")
    code, err = cli(capsys, "simulate", scene, "-o", foreign)
    assert code == 2 and "--overwrite" in err and foreign.read_text() == "my notes"


def test_unwritable_or_full_output_is_refused_before_the_run(finished, tmp_path, capsys, monkeypatch):
    scene, _ = finished
    import fiberpipe.preflight as pf

    def no_write(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    with monkeypatch.context() as m:
        m.setattr(pf.tempfile, "mkstemp", no_write)
        code, err = cli(capsys, "simulate", scene, "-o", tmp_path / "t.nc")
    assert code == 2 and "not writable" in err
    with monkeypatch.context() as m:
        m.setattr(pf.shutil, "disk_usage", lambda p: SimpleNamespace(free=10))
        code, err = cli(capsys, "simulate", scene, "-o", tmp_path / "t.nc")
    assert code == 2 and "only 10 B are free" in err
    code, err = cli(capsys, "simulate", write_scene(tmp_path / "big.yaml", {**TINY, "n_fibers": 2**30, "replicas": 4096,
                                                                              "volume_fraction": 0.05}), "-o", tmp_path / "b.nc")  # fmt: skip
    assert code == 2 and "memory" in err and not (tmp_path / "b.nc.part").exists()


class Crash(Exception):
    pass


def crash_at(step):
    def progress(s, total):
        if s >= step:
            raise Crash

    return progress


def test_partial_run_needs_resume_or_overwrite(tmp_path, capsys):
    scene = write_scene(tmp_path / "s.yaml", TINY)
    out = tmp_path / "t.nc"
    with pytest.raises(Crash):
        run(load_scene(scene), out, progress=crash_at(10))
    part, check = ckpt.part_path(out), ckpt.checkpoint_path(out)
    kept = digest(part), digest(check)
    code, err = cli(capsys, "simulate", scene, "-o", out)
    assert code == 2 and "--resume" in err and (digest(part), digest(check)) == kept
    check.write_bytes(check.read_bytes()[:100])  # a torn checkpoint: a one-line input error, not BadZipFile
    code, err = cli(capsys, "simulate", scene, "-o", out, "--resume")
    assert code == 2 and "damaged" in err and str(check) in err
    assert cli(capsys, "simulate", scene, "-o", out, "--overwrite")[0] == 0
    with open_trajectory(out) as t:
        assert t.meta.complete and t.meta.n_frames == 5


# ---- stopped runs ----------------------------------------------------------------------------------------
def test_sigterm_writes_a_final_checkpoint_and_resume_completes(tmp_path, capsys):
    scene = load_scene(TINY)
    ref = tmp_path / "ref.nc"
    run(scene, ref)
    out = tmp_path / "t.nc"

    def stop(step, total):  # the signal arrives during the run, after the second frame
        if step == 10:
            os.kill(os.getpid(), signal.SIGTERM)

    handler = signal.getsignal(signal.SIGTERM)
    with pytest.raises(RunStopped, match="stopped by SIGTERM at step 10.*--resume"):
        run(scene, out, progress=stop)
    assert signal.getsignal(signal.SIGTERM) == handler  # restored
    assert not out.exists() and ckpt.checkpoint_path(out).exists()
    state, *_ = ckpt.load_checkpoint(ckpt.checkpoint_path(out), State)
    assert state.step == 10  # the final checkpoint: the step the run stopped at, with its frame written
    with pytest.warns(UserWarning, match="using 3 of its 3 frames, up to step 10"):
        open_trajectory(ckpt.part_path(out), allow_partial=True).close()
    run(scene, out, resume=True)
    with netCDF4.Dataset(ref) as a, netCDF4.Dataset(out) as b:
        a.set_auto_mask(False)
        b.set_auto_mask(False)
        for name in ("step", "time", "center", "quaternion", "unwrapped_center"):
            np.testing.assert_array_equal(a[name][:], b[name][:], err_msg=name)


def test_a_signal_between_frames_checkpoints_mid_frame(tmp_path, monkeypatch):
    """A stop inside a long frame interval: the final checkpoint is of the current step, not the last frame's."""
    import fiberpipe.simulation as sim

    scene = load_scene({**TINY, "output": {"every": 0.002, "series_every": 5}})  # one frame interval of 20 steps
    monkeypatch.setattr(sim, "POLL_SECONDS", 1e-9)  # advance one step at a time
    monkeypatch.setattr(sim, "FIRST_PIECE_STEPS", 1)
    real_write = sim._write_series

    def signal_at_step_7(writers, records, every):
        real_write(writers, records, every)
        if any(r.step == 5 for r in records):
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(sim, "_write_series", signal_at_step_7)
    out = tmp_path / "t.nc"
    with pytest.raises(RunStopped, match="stopped by SIGINT"):
        run(scene, out)
    state, *_ = ckpt.load_checkpoint(ckpt.checkpoint_path(out), State)
    assert state.step == 6  # the record of step 5 comes with the step 5 -> 6; the run stops right there
    monkeypatch.setattr(sim, "_write_series", real_write)
    run(scene, out, resume=True)
    ref = tmp_path / "ref.nc"
    run(scene, ref)
    with netCDF4.Dataset(ref) as a, netCDF4.Dataset(out) as b:
        a.set_auto_mask(False)
        b.set_auto_mask(False)
        for name in ("step", "center", "quaternion", "series_step"):
            np.testing.assert_array_equal(a[name][:], b[name][:], err_msg=name)


def test_disk_full_stops_with_one_line_and_keeps_the_checkpoint(tmp_path, capsys, monkeypatch):
    scene = write_scene(tmp_path / "s.yaml", TINY)
    out = tmp_path / "t.nc"
    import fiberpipe.simulation as sim

    real = sim._write_frame

    def full_after_two(writers, state, index, dt):
        if index >= 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(ckpt.part_path(out)))
        real(writers, state, index, dt)

    monkeypatch.setattr(sim, "_write_frame", full_after_two)
    code, err = cli(capsys, "simulate", scene, "-o", out)
    assert code == 3 and "no space left" in err and "checkpoint of step 5" in err and "--resume" in err
    monkeypatch.setattr(sim, "_write_frame", real)
    assert cli(capsys, "simulate", scene, "-o", out, "--resume")[0] == 0
    with open_trajectory(out) as t:
        assert t.meta.n_frames == 5


def test_an_earlier_failure_file_is_kept(tmp_path):
    from fiberpipe.simulation import _unused

    first = tmp_path / "t.failed.nc"
    assert _unused(first) == first
    first.write_text("old")
    assert _unused(first) == tmp_path / "t.failed.1.nc"


# ---- the real process ------------------------------------------------------------------------------------
def _fiberpipe(*args, **kw):
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    return subprocess.Popen([sys.executable, "-m", "fiberpipe.cli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)  # fmt: skip


@pytest.mark.slow  # a fresh interpreter imports for ~5 s on the 2-core machine
def test_a_real_process_reports_input_errors_in_one_line(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_bytes(b"\x00\x01binary")
    proc = _fiberpipe("simulate", scene, "-o", tmp_path / "t.nc")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2 and err.strip().count("\n") == 0 and "binary" in err and "Traceback" not in err


@pytest.mark.slow
def test_sigterm_to_a_real_process_keeps_the_checkpoint(tmp_path):
    import time

    scene = write_scene(tmp_path / "s.yaml", {**TINY, "n_fibers": 60, "volume_fraction": 0.05, "dt": 1e-5,
                                               "t_end": 0.2, "output": {"every": 0.0005, "series_every": 50}})  # fmt: skip
    out = tmp_path / "t.nc"
    proc = _fiberpipe("simulate", scene, "-o", out)
    deadline = time.time() + 120
    while not ckpt.checkpoint_path(out).exists() or ckpt.load_checkpoint(ckpt.checkpoint_path(out), State)[0].step < 100:
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 3 and "stopped by SIGTERM" in err and "Traceback" not in err, err
    state, *_ = ckpt.load_checkpoint(ckpt.checkpoint_path(out), State)
    with pytest.warns(UserWarning, match="using"):
        with open_trajectory(ckpt.part_path(out), allow_partial=True) as t:
            assert int(t.frame_values("step")[-1]) <= state.step


def test_resume_never_replaces_a_trajectory_of_another_scene(finished, tmp_path, capsys):
    scene, traj = finished
    out = tmp_path / "t.nc"
    out.write_bytes(traj.read_bytes())
    other = write_scene(tmp_path / "other.yaml", {**TINY, "seed": 99})
    code, err = cli(capsys, "simulate", other, "-o", out, "--resume")
    assert code == 2 and "not a complete trajectory of this scene" in err and digest(out) == digest(traj)


@pytest.mark.gpu
@pytest.mark.parametrize("model", ["rigid", "flexible"])
def test_gpu_runs_in_pieces_and_resumed_are_bit_identical(tmp_path, monkeypatch, model):
    """The run loop advances in pieces of ~POLL_SECONDS (to notice stop signals): on the GPU too the pieces,
    and a stop and --resume, must not change a bit of the trajectory."""
    from conftest import require_cuda

    require_cuda()
    import fiberpipe.simulation as sim

    if model == "rigid":
        cfg = {**TINY, "n_fibers": 200, "volume_fraction": 0.05, "dt": 1e-5, "t_end": 0.004, "backend": "cupy",
               "output": {"every": 0.001, "series_every": 10}}  # fmt: skip
    else:
        cfg = yaml.safe_load((Path(__file__).resolve().parents[1] / "config/scenes/flexible_example.yaml").read_text())
        cfg.update(backend="cupy", t_end=40 * cfg["dt"], output={"every": 10 * cfg["dt"], "series_every": 5})
    scene = load_scene(cfg)
    whole = tmp_path / "whole.nc"
    monkeypatch.setattr(sim, "FIRST_PIECE_STEPS", 10**9)  # one advance per frame interval, as before pieces
    run(scene, whole)
    monkeypatch.setattr(sim, "FIRST_PIECE_STEPS", 7)  # pieces that cut through the backend's own chunks
    monkeypatch.setattr(sim, "POLL_SECONDS", 1e-9)
    pieces = tmp_path / "pieces.nc"
    with pytest.raises(Crash):
        run(scene, pieces, progress=crash_at(2 * scene.frame_every_steps))
    run(scene, pieces, resume=True)
    with netCDF4.Dataset(whole) as a, netCDF4.Dataset(pieces) as b:
        a.set_auto_mask(False)
        b.set_auto_mask(False)
        for name in ("step", "center", "quaternion", "unwrapped_center", "series_step"):
            np.testing.assert_array_equal(a[name][:], b[name][:], err_msg=name)
        # the in-run stress: bitwise on NumPy (tests/test_simulation.py); the GPU kernels' stress reduction is only
        # promised to round-off here
        np.testing.assert_allclose(a["series_stress"][:], b["series_stress"][:], rtol=1e-12, atol=1e-12)
