"""Run outputs: per-replica netCDF trajectories (docs/trajectory.md) and atomic checkpoints."""
