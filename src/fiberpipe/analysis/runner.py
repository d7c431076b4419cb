"""Run an analysis over trajectory files and write a self-describing netCDF (``fiberpipe analyze``).

``run(kind, trajectories, out, **params)`` takes the kind's class from the catalogue (analysis/catalogue.py),
validates the parameters against its declarations, checks the output path (preflight.check_output), computes
(analysis/base.py: every input through the checked reader, ``chunk`` frames at a time, stacked along ``run``,
block statistics) and writes ``out`` atomically (``out.tmp`` then os.replace).

CLI: ``fiberpipe analyze KIND TRAJ.nc [TRAJ2.nc ...] -o OUT.nc [--name value ...] [--allow-partial] [--overwrite]``;
values are read with the scene's strict YAML (config_yaml.parse_value: ``--r_max 30``, ``--start 1e9``,
``--directions y``, ``--max_fibers null``) and checked against each parameter's range; the help lists every
kind's parameters from their declarations. Bad kinds or parameters raise ``AnalysisError`` (a ValueError) whose
message names the key and the allowed values.
"""

from __future__ import annotations

import argparse
import os

import xarray as xr

from ..config_yaml import parse_value
from ..preflight import check_output, is_analysis_output
from .base import AnalysisError
from .catalogue import KINDS, UnknownKindError, analysis_class, help_text

__all__ = ["KINDS", "AnalysisError", "UnknownKindError", "add_cli", "main_analyze", "parse_rest", "run", "validate",
           "write_atomic"]  # fmt: skip


def validate(kind: str, params: dict) -> dict:
    """Full parameter set of ``kind``: defaults overridden by ``params``; unknown keys and bad values raise."""
    return analysis_class(kind).validate(params)


def write_atomic(ds: xr.Dataset, out: str) -> None:
    """Write ``ds`` to ``out`` through ``out + '.tmp'`` and os.replace, so ``out`` is never half written."""
    tmp = str(out) + ".tmp"
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    try:
        ds.to_netcdf(tmp)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def run(kind: str, trajectories: list[str], out: str, *, allow_partial: bool = False, overwrite: bool = False,
        **params) -> xr.Dataset:
    """Analyse ``trajectories`` with analysis ``kind`` and write the result to ``out``; returns the dataset.

    Every input goes through the checked reader (io/reader.py; ``allow_partial`` admits unfinished runs' files).
    ``out`` must not be an input, a directory or a device; an existing file there is replaced only if it is an
    earlier analysis output, or with ``overwrite`` (preflight.check_output)."""
    analysis = analysis_class(kind)(**params)
    if not trajectories:
        raise AnalysisError("trajectories", "give at least one trajectory file")
    check_output(out, inputs=trajectories, overwrite=overwrite, replaceable=is_analysis_output)
    ds = analysis.compute(*trajectories, allow_partial=allow_partial).dataset
    write_atomic(ds, out)
    return ds


# ---- command line -------------------------------------------------------------------------------------------
def add_cli(subparsers) -> argparse.ArgumentParser:
    """Register ``analyze KIND TRAJ.nc [TRAJ2.nc ...] -o OUT.nc [--name value ...]`` on an argparse subparsers.

    The handler ``main_analyze`` is set as both ``func`` and ``handler`` defaults.
    """
    parser = subparsers.add_parser(
        "analyze", help="analyse trajectory files", formatter_class=argparse.RawDescriptionHelpFormatter,
        usage="%(prog)s KIND TRAJ.nc [TRAJ2.nc ...] -o OUT.nc [--name value ...]", epilog=help_text(),
    )  # fmt: skip
    parser.add_argument("kind", help=f"one of {sorted(KINDS)}")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="trajectories, -o OUT.nc and --name value pairs")
    parser.set_defaults(func=main_analyze, handler=main_analyze)
    return parser


FLAGS = {"--allow-partial": "allow_partial", "--overwrite": "overwrite"}
"""Options of ``analyze`` without a value."""


def parse_rest(tokens: list[str]) -> tuple[list[str], str | None, dict]:
    """Split ``TRAJ... -o OUT --name value ...`` into trajectories, output and parameters (values parsed like the
    scene's YAML, config_yaml.parse_value: 1e9 is a number). The flags ``--allow-partial`` and ``--overwrite``
    come back as True under ``allow_partial`` / ``overwrite``."""
    trajectories, out, params = [], None, {}
    k = 0
    while k < len(tokens):
        tok = tokens[k]
        if tok in ("-o", "--out", "--output"):
            if k + 1 >= len(tokens):
                raise AnalysisError("out", "-o needs a file name")
            out, k = tokens[k + 1], k + 2
            continue
        if tok in FLAGS:
            params[FLAGS[tok]] = True
            k += 1
            continue
        if tok.startswith("--"):
            name, eq, value = tok[2:].partition("=")
            if not eq:
                if k + 1 >= len(tokens):
                    raise AnalysisError(name.replace("-", "_"), "needs a value (--name value)")
                value, k = tokens[k + 1], k + 1
            try:
                params[name.replace("-", "_")] = parse_value(value)
            except ValueError as exc:
                raise AnalysisError(name, f"value {value!r} is not valid ({exc})") from None
            k += 1
            continue
        trajectories.append(tok)
        k += 1
    return trajectories, out, params


def main_analyze(args) -> int:
    """Handler of ``fiberpipe analyze``: parses the remaining tokens, runs and prints a one-line summary."""
    if args.kind in ("-h", "--help") or "-h" in args.rest or "--help" in args.rest:
        print(help_text())
        return 0
    trajectories, out, params = parse_rest(list(args.rest))
    if out is None:
        raise AnalysisError("out", "give the output file with -o OUT.nc")
    ds = run(args.kind, trajectories, out, **params)
    note = f" (phase: {ds['phase'].values})" if "phase" in ds else ""
    print(f"analysis '{args.kind}' of {len(trajectories)} file(s) written to {out}{note}")
    return 0
