"""The linked-fiber device step's block synchronisation under ThreadSanitizer (no card needed).

The host emulation runs a block as four threads meeting at a barrier at each FP_SYNC (and two-thread teams at each
team sync), so the phases of kernels/flexible_step.cu are split over threads as on a card. A missing barrier then
shows only as a rare wrong bit; ThreadSanitizer sees it every time: a thread that reads or writes what another
thread of the block writes in the same phase. The launch is dumped from the emulated backend (its arguments: the
parameters, the state and evaluation arrays, the scratch) and replayed by tests/kernels/race_driver.cpp, built with
-fsanitize=thread (Python itself cannot run under it here). The scene: tests/flexible_scenes.SHEARED (friction groups,
Coulomb breaks, attraction, Lees-Edwards crossings, Verlet rebuilds, two replicas), every group on a team. A planted
missing barrier in BlockPhases::scan gives dozens of reports (checked by hand, 2026-12-18). Needs g++ with TSan; slow.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from emulated_cupy import emulated_module
from flexible_scenes import SHEARED

from fiberpipe.backends import cpu_build
from fiberpipe.backends.kernel_source import kernel_source
from fiberpipe.engine.flexible import initial_flexible_state
from fiberpipe.scene import load_scene

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore:the smallest box side")]
DRIVER = Path(__file__).resolve().parent / "kernels" / "race_driver.cpp"
EMULATION = ("-O1", "-DFP_EMULATED_THREADS=4", "-DFP_TEAM_LANES=2", "-Xcompiler", "-pthread")


@pytest.fixture(scope="module")
def race_driver(tmp_path_factory):
    gxx = shutil.which("g++")
    if gxx is None:
        pytest.skip("g++ is not available")
    work = tmp_path_factory.mktemp("fp_races")
    (work / "k.cu").write_text(kernel_source("flexible_step.cu"))
    cmd = [gxx, "-std=c++17", "-O1", "-g", "-x", "c++", "-D__host__=", "-D__device__=", "-D__forceinline__=inline __attribute__((always_inline))",
           "-D__global__=", "-D__shared__=", "-DFP_HOST_EMULATION", "-DFP_EMULATED_THREADS=4", "-DFP_TEAM_LANES=2", "-pthread",
           "-fsanitize=thread", f"-I{work}", str(DRIVER), "-o", str(work / "race_driver")]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        if "tsan" in res.stderr.lower() or "sanitize" in res.stderr.lower():
            pytest.skip(f"g++ cannot build with ThreadSanitizer: {res.stderr[-300:]}")
        pytest.fail(f"the race driver does not build:\n{res.stderr[-3000:]}")
    return work / "race_driver"


def dumped_launch(module, sc, state, steps: int, out: Path) -> list[str]:
    """Dump the first stepping launch of ``steps`` steps (after the start's evaluation) into ``out``; the driver's
    arguments."""
    dev = module.DeviceStepFlexibleBackend(sc, state)
    dev.team_contacts = 1  # every friction group on a team of two threads
    launch = dev._kernels["k_flexible_advance"]
    found = []

    def dump(grid, block, args):
        (R, params, _, rs, iscratch, cap, step0, n, history, mode, rates, boxes, every, rows, max_rows, outcome) = args
        if int(n) < 1 or found:
            return launch(grid, block, args)
        for name, a in (("params", params), ("rscratch", rs), ("iscratch", iscratch), ("capacity", cap), ("rates", rates), ("boxes", boxes)):
            np.ascontiguousarray(a).tofile(out / f"{name}.bin")
        for k, a in enumerate(dev._device):
            np.ascontiguousarray(a).tofile(out / f"array{k}.bin")
        found.append([str(out), str(int(R)), str(int(step0)), str(int(n)), str(int(history)), str(int(mode)), str(int(every)),
                      str(int(max_rows)), str(rows.size), str(outcome.size), str(len(dev._device))])
        return launch(grid, block, args)

    dev._kernels = {**dev._kernels, "k_flexible_advance": dump}
    dev.advance(state.step + steps)
    assert found, "no stepping launch"
    return found[0]


@pytest.fixture
def emulated(monkeypatch):
    """cupy_flexible_step behind the stub cupy, its kernels in the four-thread host emulation."""
    try:
        from fiberpipe.backends.cpu_flexible import load_flexible_engine

        load_flexible_engine()
    except cpu_build.EngineUnavailable as exc:
        pytest.skip(f"the CPU engine does not build here: {exc}")
    yield from emulated_module(monkeypatch, "fiberpipe.backends.cupy_flexible_step", EMULATION)


def test_the_device_step_has_no_data_race_between_the_threads_of_a_block(race_driver, emulated, tmp_path):
    sc = load_scene(SHEARED)
    args = dumped_launch(emulated, sc, initial_flexible_state(sc), 100, tmp_path)
    res = subprocess.run([str(race_driver), *args], capture_output=True, text=True, timeout=1200)
    reports = res.stderr.count("WARNING: ThreadSanitizer")
    assert reports == 0 and res.returncode == 0, f"{reports} ThreadSanitizer reports:\n{res.stderr[:6000]}"
    steps = [int(x) for x in res.stdout.split()[1:]]
    assert steps == [int(args[3])] * sc.replicas, res.stdout  # every replica stepped the whole launch
