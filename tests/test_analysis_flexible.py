"""The analyses read linked-fiber trajectories: clusters by fiber, elastic energy from the in-run series."""
import numpy as np
import xarray as xr

from fiberpipe.analysis.runner import run as analyze
from fiberpipe.simulation import run
from fiberpipe.scene import load_scene


def test_flexible_trajectory_analyses(tmp_path):
    cfg = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "n_fibers": 12, "box": [160.0, 160.0, 160.0],
           "dt": 2e-4, "t_end": 0.2, "output": {"every": 0.02, "series_every": 50}, "seed": 3}
    traj = tmp_path / "flex.nc"
    run(load_scene(cfg), traj)
    el = analyze("elastic", [str(traj)], str(tmp_path / "el.nc"), start=0.0, block=0.05)
    energy = el["elastic_energy"].values.ravel()
    # the fibers start in their equilibrium shape and shear bends them: zero, then positive
    assert energy[0] < 1e-12 and np.nanmax(energy) > 0
    cl = analyze("clusters", [str(traj)], str(tmp_path / "cl.nc"), start=0.0, block=0.05)
    # clusters count fibers, not segments
    assert int(np.nanmax(cl["largest_size"].values)) <= 12
    assert xr.open_dataset(tmp_path / "cl.nc").attrs["analysis"] == "clusters"
