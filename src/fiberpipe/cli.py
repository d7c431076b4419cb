"""Command line: ``fiberpipe simulate | analyze | bench``, thin over the package."""
from __future__ import annotations

import argparse
import logging
import os
import sys
import time
import warnings

from . import __version__


class Progress:
    """A one-line progress report (steps/s, ETA) on stderr; plain lines every 10 % when not a terminal."""

    def __init__(self, stream=sys.stderr):
        self.stream = stream
        self.t0 = time.perf_counter()
        self.first_step = None
        self.last_decile = -1
        self.tty = stream.isatty()

    def __call__(self, step: int, total: int) -> None:
        now = time.perf_counter()
        if self.first_step is None:
            self.first_step, self.t0 = step, now
            return
        rate = (step - self.first_step) / max(now - self.t0, 1e-9)
        eta = (total - step) / rate if rate > 0 else float("inf")
        line = f"step {step}/{total} ({100 * step / total:5.1f} %)  {rate:,.0f} steps/s  ETA {eta:,.0f} s"
        if self.tty:
            self.stream.write("\r" + line)
            self.stream.flush()
        elif int(10 * step / total) > self.last_decile:
            self.last_decile = int(10 * step / total)
            self.stream.write(line + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")


def _simulate(args) -> int:
    from .models import model_of
    from .simulation import run
    from .preflight import check_memory, simulation_outputs_state
    from .scene import load_scene

    scene = load_scene(args.scene, overrides={"backend": args.backend} if args.backend else None)
    check_memory(scene)
    state = simulation_outputs_state(scene, args.output, scene_file=args.scene, resume=args.resume, overwrite=args.overwrite)
    if state == "complete":
        print(f"fiberpipe: {args.output} is already a complete run of this scene; nothing to do (--overwrite runs it again)")
        return 0
    model = model_of(scene)
    for line in model.run_log(scene):
        print(f"fiberpipe: {line}", file=sys.stderr)
    if args.dry_run:
        model.backend(model.resolve(scene))  # its module loads (cupy present, ...)
        print(f"fiberpipe: dry run: {args.scene} is valid and {args.output} can be written; nothing simulated")
        return 0
    progress = Progress()
    try:
        summary = run(scene, args.output, resume=args.resume, progress=progress)
    finally:
        progress.close()
    print(summary.log_line(scene.n_fibers, scene.replicas))
    return 0


def _suggest_dt(args) -> int:
    from .config_yaml import read_file
    from .stability import suggest_dt

    text = args.tolerance.strip()
    tolerance = float(text[:-1]) / 100.0 if text.endswith("%") else float(text)
    if not 0 < tolerance < 1:
        raise ValueError(f"--tolerance must be in (0, 1) or (0 %, 100 %), got {args.tolerance}")
    from .scene import load_scene

    load_scene(args.scene)  # validate first: errors name the key
    config = read_file(args.scene)  # the same strict YAML (numbers in any spelling, no duplicate keys)
    if not args.check_strain > 0:
        raise ValueError(f"--check-strain must be > 0, got {args.check_strain}")
    if args.check_accuracy and config.get("model") != "flexible":
        raise ValueError("--check-accuracy applies to linked-fiber scenes (model: flexible); a rigid scene's accuracy"
                         " bound is calibrated against the speed-accuracy sweeps (docs/speed_accuracy.md)")
    out = suggest_dt(config, tolerance=tolerance, steps=args.steps)
    for pr in out["probes"]:
        state = "stable" if pr.stable else f"fails ({pr.reason} at step {pr.failed_at_step})"
        print(f"  dt = {pr.dt:.1e}: {state}")
    if out["dt_accuracy"] is None:  # flexible: three stability limits, no calibrated accuracy constant
        print(f"limits: elastic modes {out['dt_elastic']:.2e}, attractive contact {out['dt_contact']:.2e},"
              f" probed run {out['dt_stability_limit']}; binding: {out['binding']}")
        if out["caution"]:
            print(f"caution: {out['caution']}")
        if not args.check_accuracy:
            print(f"suggested: dt = {out['dt']:.1e} (half the binding limit), precision = {out['precision']}; no"
                  f" calibrated dt error for linked fibers: --check-accuracy measures it (dt against dt/2)")
            return 0
        return _check_flexible_accuracy(config, out["dt"], tolerance, args.check_strain)
    print(f"stability limit: {out['dt_stability_limit']}  accuracy limit for {tolerance:.2%}: {out['dt_accuracy']:.2e}")
    if out["accuracy_note"]:
        print(out["accuracy_note"])
    print(f"suggested: dt = {out['dt']:.1e}, precision = {out['precision']}  (Brownian step / repulsion range = {out['delta']:.3f})")
    return 0


def _check_flexible_accuracy(config: dict, dt: float, tolerance: float, strain: float) -> int:
    from .scene import load_scene
    from .stability import check_flexible_accuracy

    scene = load_scene(config)
    accepted, checks = check_flexible_accuracy(config, scene, dt, tolerance, strain=strain, skip=0.2 * strain)
    for c in checks:
        if c.failure:
            print(f"  dt = {c.dt:.1e} against dt/2: {c.failure}")
            continue
        pct = lambda x: f"{100 * x:.2g} %"  # noqa: E731
        parts = [f"{k} {pct(c.difference[k])} +- {pct(c.difference_sem[k])} (error <= {pct(c.error_bound[k])})" for k in c.difference]
        print(f"  dt = {c.dt:.1e} against dt/2 over strain {strain:g}: " + ("; ".join(parts) or "nothing resolved from zero"))
    if accepted is None:
        print(f"no dt down to {checks[-1].dt:.1e} was shown to be within {tolerance:.2%}: run a longer check"
              f" (--check-strain) or a convergence study (docs/flexible.md)")
        return 1
    print(f"suggested: dt = {accepted:.1e}, precision = float64; measured within {tolerance:.2%} on the probed scene")
    return 0


def _stability_map(args) -> int:
    from .io.checkpoint import atomic_write_bytes
    from .preflight import check_output
    from .stability import stability_map

    check_output(args.output, overwrite=True)  # a directory, device or unwritable place is refused before the work
    base = {"aspect_ratio": args.aspect_ratio, "n_fibers": args.n_fibers, "volume_fraction": args.volume_fraction,
            "max_overlap": args.max_overlap, "backend": args.backend}
    if args.integrator != "ab2":
        base["integrator"] = args.integrator
    ds = stability_map(base, a_rep=_floats(args.a_rep), f_rep=_floats(args.f_rep), peclet=_floats(args.peclet), steps=args.steps)
    atomic_write_bytes(args.output, ds.to_netcdf())
    print(ds.to_dataframe().to_string())
    if args.png:
        from .plots.stability_map import plot

        plot(ds, args.png)
    return 0


def _speed_accuracy(args) -> int:
    from .speed_accuracy import SCENES, sweep

    if args.scene not in SCENES:
        raise ValueError(f"unknown speed-accuracy scene {args.scene!r}; allowed: {sorted(SCENES)}")
    from .preflight import check_output

    check_output(args.output, overwrite=True)
    ds = sweep(args.scene, _floats(args.dts) if args.dts else None, backend=args.backend, precision=args.precision,
               integrator=args.integrator)
    part = args.output + ".part"  # through a file: any netCDF engine (netCDF4 or scipy) can write it
    ds.to_netcdf(part)
    os.replace(part, args.output)
    print(ds.drop_vars([v for v in ds.data_vars if v.endswith("_reference")]).to_dataframe().to_string())
    return 0


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v]


def _bench(args) -> int:
    from .bench import main as bench_main

    return bench_main(args)


WITHOUT_ANALYSES = ("simulate", "bench")
"""Commands that need no analysis layer: their parser is built without it (its import, xarray's aside, costs about a
second of every workflow simulate job)."""


def build_parser(analyses: bool = True) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fiberpipe", description=__doc__)
    parser.add_argument("--version", action="version", version=f"fiberpipe {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="run a scene (YAML) and write its trajectory")
    sim.add_argument("scene", help="scene YAML file")
    sim.add_argument("-o", "--output", required=True, help="trajectory file (.nc)")
    sim.add_argument("--backend", choices=["numpy", "cupy", "cpu", "auto"], help="override the scene's backend")
    sim.add_argument("--resume", action="store_true",
                     help="continue from the last checkpoint (a complete output: say so and exit 0)")
    sim.add_argument("--overwrite", action="store_true",
                     help="replace an existing output or discard a partial run (the old file stays until the new run is complete)")
    sim.add_argument("--dry-run", action="store_true", help="validate the scene and the outputs, simulate nothing")
    sim.set_defaults(func=_simulate)

    add_cli = None
    if analyses:
        try:
            from .analysis.runner import add_cli
        except ImportError:  # analysis layer not installed
            pass
    if add_cli is not None:
        add_cli(sub)

    sug = sub.add_parser("suggest-dt", help="probe a scene's stability limit and suggest a time step and precision")
    sug.add_argument("scene")
    sug.add_argument("--tolerance", default="1%", help="accuracy target, e.g. 1%% or 0.01")
    sug.add_argument("--steps", type=int, default=1500, help="steps per stability probe")
    sug.add_argument("--check-accuracy", action="store_true",
                     help="linked fibers: run the probed scene at dt and dt/2 and halve dt until the measured error is within the tolerance")
    sug.add_argument("--check-strain", type=float, default=0.5, help="strain of each accuracy-check run (after 0.2 x it unsampled)")
    sug.set_defaults(func=_suggest_dt)

    smap = sub.add_parser("stability-map", help="largest stable dt against a_rep, f_rep and Pe (netCDF)")
    smap.add_argument("-o", "--output", required=True)
    smap.add_argument("--a-rep", default="5,10,20,40")
    smap.add_argument("--f-rep", default="10,150,1000")
    smap.add_argument("--peclet", default="0,1,100")
    smap.add_argument("--aspect-ratio", type=float, default=5.0)
    smap.add_argument("--n-fibers", type=int, default=150)
    smap.add_argument("--volume-fraction", type=float, default=0.15)
    smap.add_argument("--max-overlap", type=float, default=1.0)
    smap.add_argument("--steps", type=int, default=1000)
    smap.add_argument("--backend", default="numpy", choices=["numpy", "cpu", "auto"])
    smap.add_argument("--integrator", default="ab2", choices=["ab2", "split"], help="scene key integrator")
    smap.add_argument("--png", help="also draw the chart (python -m fiberpipe.plots.stability_map) and its CSV")
    smap.set_defaults(func=_stability_map)

    spa = sub.add_parser("speed-accuracy", help="sweep a reference scene over dt: error against cost (netCDF)")
    spa.add_argument("scene", help="jeffery | diffusion | rheology_pe1 | rheology_pe1000 | solid | flexible")
    spa.add_argument("-o", "--output", required=True)
    spa.add_argument("--dts", help="comma-separated time steps (default: the scene's ladder)")
    spa.add_argument("--backend", default="numpy", choices=["numpy", "cupy", "cpu", "auto"])
    spa.add_argument("--precision", default="float64", choices=["float64", "float32"])
    spa.add_argument("--integrator", default="ab2", choices=["ab2", "split"], help="scene key integrator (rigid scenes)")
    spa.set_defaults(func=_speed_accuracy)

    bench = sub.add_parser("bench", help="time the simulator: fiber-steps per second against N")
    bench.add_argument("--backend", default="numpy", help="numpy, cpu, auto or cupy; comma-separated to compare back to back")
    bench.add_argument("--sizes", default="250,1000,4000", help="comma-separated fiber numbers")
    bench.add_argument("--steps", type=int, default=200)
    bench.add_argument("--precision", default="auto", choices=["auto", "float32", "float64"],
                       help="auto: float32 on cupy, float64 elsewhere")
    bench.add_argument("--volume-fraction", type=float, default=0.05)
    bench.add_argument("--aspect-ratio", type=float, default=10.0)
    bench.add_argument("--init", default="random", choices=["random", "lattice"])
    bench.add_argument("--replicas", type=int, default=1)
    bench.add_argument("--min-seconds", type=float, default=0.0, help="repeat the timed steps until this much wall time")
    bench.add_argument("--append", metavar="MD", help="append the table to this markdown file (docs/benchmarks.md)")
    bench.set_defaults(func=_bench)
    return parser


TRACEBACK_ENV = "FIBERPIPE_TRACEBACK"
"""Set to 1 to see the Python traceback of an internal error (otherwise one line)."""


class _StderrLines(logging.Handler):
    """A logging handler that prints each record as one line on the current sys.stderr."""

    def emit(self, record):
        print(self.format(record), file=sys.stderr)


def _setup_logging() -> None:
    """Library progress reports (logger 'fiberpipe', e.g. the random placement) as 'fiberpipe: ...' lines."""
    logger = logging.getLogger("fiberpipe")
    if not any(getattr(h, "_fiberpipe_cli", False) for h in logger.handlers):
        handler = _StderrLines()
        handler.setFormatter(logging.Formatter("fiberpipe: %(message)s"))
        handler._fiberpipe_cli = True
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)
        logger.propagate = False


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text


def main(argv=None) -> int:
    """Exit codes: 0 done (or nothing to do), 2 bad input (scene, files, parameters, outputs, resources),
    3 run stopped (blow-up, signal, full disk) with what was kept, 1 internal error (a bug: please report)."""
    from .engine.errors import BlowUp, RunStopped
    from .scene import ConfigError

    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(analyses=not argv or argv[0] not in WITHOUT_ANALYSES).parse_args(argv)
    _setup_logging()
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = lambda msg, *a, **k: print(f"fiberpipe: warning: {_one_line(msg)}", file=sys.stderr)
        try:
            return args.func(args)
        except ConfigError as exc:
            where = f" {exc.source}" if getattr(exc, "source", None) else ""
            print(f"fiberpipe: invalid scene{where}: {_one_line(exc)}", file=sys.stderr)
            return 2
        except (BlowUp, RunStopped) as exc:
            print(f"fiberpipe: run stopped: {_one_line(exc)}", file=sys.stderr)
            return 3
        except KeyboardInterrupt:
            print("fiberpipe: interrupted; no output was written (outputs appear only when complete)", file=sys.stderr)
            return 3
        except MemoryError as exc:
            print(f"fiberpipe: error: out of memory ({_one_line(exc)}); use fewer fibers, replicas or frames", file=sys.stderr)
            return 2
        except OSError as exc:
            name = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
            print(f"fiberpipe: error: {name}{exc.strerror or _one_line(exc)}", file=sys.stderr)
            return 2
        except (ValueError, RuntimeError) as exc:
            print(f"fiberpipe: error: {_one_line(exc)}", file=sys.stderr)
            return 2
        except Exception as exc:  # a bug: one line, the traceback on request
            if os.environ.get(TRACEBACK_ENV) == "1":
                raise
            print(f"fiberpipe: internal error: {type(exc).__name__}: {_one_line(exc)} (a bug, please report it; "
                  f"{TRACEBACK_ENV}=1 shows the traceback)", file=sys.stderr)  # fmt: skip
            return 1


if __name__ == "__main__":
    sys.exit(main())
