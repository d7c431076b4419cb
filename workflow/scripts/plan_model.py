"""The plan's model: points, simulations, batches and analyses of a config (figure builders: fiberplan.py for
chapter 3 and appendix A, fiberplan_flexible.py for chapter 4; both import this module, and nothing here imports
them).

* A **point** is a scene without its seed; a **simulation** is a point plus one seed. Both are named by their
  readable parameters plus a short hash of the complete scene, e.g.
  ``rp5_phi0.45_pe0_lattice-3fa2c1`` (point) and ``rp5_phi0.45_pe0_lattice-3fa2c1_s1`` (simulation), so a scene
  that two figures ask for is one simulation, and any change of a scene value gives a new name (never a stale
  trajectory under an old name).
* The time step: ``rule: auto`` is fiberpipe.step_laws.planned_dt, a fixed ``dt`` is checked against the measured
  stability law (fiberpipe.step_laws.dt_within_stability_law), else the Courant-type rule
  fiberpipe.step_laws.courant_dt; ``timestep.dt`` fixes it.
* The box and N: fiberpipe.sizing (the smallest cubic box of ``box_min_L`` fiber lengths that also fits the image
  reach, filled to phi); lattice starts: fiberpipe.engine.initial decides what fits.
* Durations: a scene at rest or with Pe < 1e-2 runs to ``t_rest`` (units 1/D_R); a sheared scene runs to the
  strain Pe t_rest (the same time in units of 1/D_R), raised to at least ``strain_min`` when Pe >=
  ``strain_min_from_pe`` (default 1) and cut at ``strain_max`` (units 1/shear rate, t* = strain).
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import os
from dataclasses import dataclass, field

from fiberpipe.engine.initial import LATTICE_GAP, LATTICE_KINDS, InitialisationError, lattice_gap
from fiberpipe.physics.geometry import close_packing
from fiberpipe.flexible_scene import FlexibleScene
from fiberpipe.scene import DEFAULTS, ROTATIONAL_TIME_SCALE_BELOW_PECLET, Scene, fiber_volume
from fiberpipe.sizing import fibers_to_fill, minimum_box_side
from fiberpipe.step_laws import (SPLIT_MEASURED_MAX_PECLET, SPLIT_MEASURED_RANGE, automatic_integrator, courant_dt,
                                 dt_within_stability_law, planned_dt)

LOW_PECLET = ROTATIONAL_TIME_SCALE_BELOW_PECLET
"""Below this Pe the engine's time unit is 1/D_R (Eq. 3.6; the scene's rule, fiberpipe.scene)."""
KINDS = ("stress", "order", "pairs", "hexatic", "diffusion", "phase", "clusters", "segregation", "elastic")


def per_replica_keys(scene: dict) -> tuple[str, ...]:
    """The keys of a workflow scene that may differ between the replicas of one run (its schema's PER_REPLICA_KEYS)."""
    return (FlexibleScene if scene.get("model") == "flexible" else Scene).PER_REPLICA_KEYS


def sig(x: float, digits: int = 3) -> float:
    """x rounded to ``digits`` significant digits (stable names and hashes)."""
    if x == 0:
        return 0.0
    return float(f"{x:.{digits}g}")


def fmt(x: float) -> str:
    return f"{x:g}".replace("+", "")


def short_hash(obj) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:6]


def cli_args(args: dict) -> list[str]:
    """``--name value`` tokens of ``fiberpipe analyze`` (floats to 12 digits, None as null)."""
    out = []
    for k, v in args.items():
        out += [f"--{k}", f"{v:.12g}" if isinstance(v, float) else ("null" if v is None else str(v))]
    return out


@dataclass
class Sim:
    name: str
    point: str
    scene: dict
    parent: str | None = None  # simulation whose last frame is the initial state
    meta: dict = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return round(self.scene["t_end"] / self.scene["dt"])


class Plan:
    """Everything a config asks for. ``sims``: name -> Sim; ``points``: point -> [sim names];
    ``figures``: figure id -> its input (:func:`figure_input`: title, scale, options, rows), made by ``builders``
    (figure id -> builder(plan, config entry); fiberplan.FIGURES) for every figure the config names."""

    def __init__(self, config: dict, results: str = "results", builders: dict | None = None):
        self.config = config
        self.results = results.rstrip("/")
        self.sims: dict[str, Sim] = {}
        self.points: dict[str, list[str]] = {}
        self.point_meta: dict[str, dict] = {}
        self.analyses: set[tuple[str, str]] = set()
        self.figures: dict[str, dict] = {}
        self.warnings: list[str] = []
        self.shared: dict[str, object] = {}  # state that the builders of several figures share (fiberplan_flexible)
        for fig_id, builder in (builders or {}).items():
            if fig_id in config.get("figures", {}):
                self.figures[fig_id] = builder(self, config["figures"][fig_id])
        self.batches: dict[str, list[str]] = {}  # batch -> member simulations (replica r = members[r])
        self.batch_of: dict[str, str] = {}  # member simulation -> its batch
        self._group_batches()

    # ---- paths --------------------------------------------------------------------------------------
    def traj(self, sim: str) -> str:
        return f"{self.results}/sims/{sim}/traj.nc"

    def batch_traj(self, batch: str) -> str:
        """The ``-o`` of a batch's ``fiberpipe simulate``: replica r writes traj_r{r:03d}.nc beside it."""
        return f"{self.results}/batches/{batch}/traj.nc"

    # ---- batches ------------------------------------------------------------------------------------
    def _group_batches(self) -> None:
        """Group simulations that can share one ``fiberpipe simulate`` as replicas (config ``batch``).

        Members share everything but their seed and the keys their model lets differ per replica (PER_REPLICA_KEYS:
        the rigid model's Pe, within one time-scale regime, the scene's rule; the linked fibers' friction and
        attraction), start from no other run's frame, and their trajectories do not exist yet: a finished simulation
        is never rerun, and a seed added later forms a batch of the new simulations only. Each member is the run of
        its own seed (``seed`` as a list, Scene.noise_key) and parameters, so its trajectory does not depend on the
        batch it ran in. Linked fibers batch on ``backend: cupy`` only (the device step gives each replica its own
        block; the CPU engine gives each one thread, and a workflow job has one, so a batch there would only
        serialise its members). ``max_fibers`` counts segments for them (the device holds per-segment state).
        """
        spec = {"max_replicas": 1, "max_fibers": 10**9, **self.config.get("batch", {})}
        cap_r, cap_n = int(spec["max_replicas"]), int(spec["max_fibers"])
        if cap_r < 2:
            return
        groups: dict[str, list[str]] = {}
        for name, sim in self.sims.items():
            sc = sim.scene
            flexible = sc.get("model") == "flexible"
            if sim.parent or (flexible and sc.get("backend") != "cupy") or os.path.exists(self.traj(name)):
                continue
            key = {k: v for k, v in sc.items() if k not in ("seed", "title", *per_replica_keys(sc))}
            if not flexible:
                key["regime"] = float(sc.get("peclet", 0.0)) < LOW_PECLET
            groups.setdefault(short_hash(key), []).append(name)
        for members in groups.values():
            first = self.sims[members[0]].scene
            n = int(first["n_fibers"]) * int(first.get("segments", 1))
            size = max(1, min(cap_r, cap_n // max(n, 1)))
            members = sorted(members)
            for k in range(0, len(members), size):
                chunk = members[k:k + size]
                if len(chunk) < 2:
                    continue
                batch = f"batch_{self.sims[chunk[0]].point}_x{len(chunk)}-{short_hash(chunk)}"
                self.batches[batch] = chunk
                for m in chunk:
                    self.batch_of[m] = batch

    def batch_scene(self, batch: str) -> dict:
        """The scene of a batch: its members' common scene with one seed and one value of each per-replica key (Pe;
        friction and attraction) per replica."""
        members = [self.sims[m].scene for m in self.batches[batch]]
        scene = {k: v for k, v in members[0].items() if k != "title"}
        scene.update(replicas=len(members), seed=[int(m["seed"]) for m in members], title=batch)
        for key in per_replica_keys(members[0]):
            if key in members[0]:
                scene[key] = [float(m[key]) for m in members]
        return scene

    def batch_member_file(self, sim: str) -> str:
        """The file replica r of ``sim``'s batch writes (fiberpipe.io.trajectory.replica_paths)."""
        batch = self.batch_of[sim]
        r = self.batches[batch].index(sim)
        return f"{self.results}/batches/{batch}/traj_r{r:03d}.nc"

    def analysis(self, point: str, kind: str) -> str:
        self.analyses.add((point, kind))
        return f"{self.results}/analysis/{point}/{kind}.nc"

    # ---- scenes -------------------------------------------------------------------------------------
    def interaction(self, spec: dict) -> dict:
        """The pair law of a figure's points: the config's ``scene.interaction`` updated by the spec's own."""
        return {**self.config["scene"]["interaction"], **spec.get("interaction", {})}

    def integrator(self, spec: dict, pe: float, mass: float = 0.0) -> str:
        """The integrator of a figure's point at Pe ``pe``: the spec's ``integrator``, else ``scene.integrator``, else
        ab2; ``auto`` is fiberpipe.step_laws.automatic_integrator (split where it was measured against AB2, ab2
        elsewhere). The inertial model (mass > 0) has its own exact update: a figure of it that asks for split is
        refused."""
        name = spec.get("integrator", self.config["scene"].get("integrator", "ab2"))
        if name == "auto":
            return automatic_integrator(pe, mass)
        if mass and name != "ab2":
            raise ValueError(f"integrator {name!r} is for the inertialess model; a figure with mass > 0 must use ab2"
                             " (set `integrator: ab2` on that figure)")
        return name

    def timestep(self, spec: dict, rp: float, pe: float, mass: float = 0.0) -> float:
        """dt of a point: ``rule: auto`` (fiberpipe.step_laws.planned_dt: half the measured stability law of the
        point's integrator, within the accuracy ``tolerance`` for AB2), a fixed ``dt`` (kept where it is inside that
        law; where it is not, half the law, named in the plan's warnings), or the Courant-type rule of the module
        docstring. The inertial model's points (mass > 0) take a fixed ``dt`` as it is."""
        ts = {**self.config["timestep"], **spec.get("timestep", {})}
        it = self.interaction(spec)
        a, f = float(it["a_rep"]), float(it["f_rep"])
        integrator = self.integrator(spec, pe, mass)
        if mass and ts.get("dt"):  # the inertial model's exact update (appendix A): the AB2 laws do not apply
            return float(ts["dt"])
        if ts.get("rule") == "auto":
            step = planned_dt(rp, pe, a, f, tolerance=float(ts.get("tolerance", 0.01)), dt_max=float(ts["dt_max"]),
                              integrator=integrator)
            return step.dt
        if ts.get("dt"):
            dt, why = dt_within_stability_law(float(ts["dt"]), rp, pe, a, f, integrator)
            if why:
                self.warnings.append(f"r_p = {fmt(rp)}, Pe = {fmt(pe)}: dt* = {fmt(float(ts['dt']))} is beyond {why}"
                                     f" (fiberpipe.step_laws); its points use dt* = {fmt(dt)}")
            return dt
        return courant_dt(rp, pe, a, float(ts["courant"]), float(ts["dt_max"]))

    def duration(self, spec: dict, pe: float) -> float:
        d = {**self.config["duration"], **spec.get("duration", {})}
        if pe < LOW_PECLET:
            return float(d["t_rest"])
        strain = pe * float(d["t_rest"])  # the same time in units of 1/D_R as a scene at rest
        if pe >= float(d.get("strain_min_from_pe", 1.0)):
            strain = max(strain, float(d["strain_min"]))
        return float(min(strain, float(d["strain_max"])))

    def n_fibers(self, spec: dict, rp: float, phi: float, init: str) -> int:
        """N for a cubic box of at least box_min_L fiber lengths that also fits the neighbour reach. For a lattice
        start (init lattice or hexagonal) that does not fit that box, the side is raised to a whole number of
        lattice pitches L + 2 b + gap (fiberpipe.engine.initial.lattice_shape decides what fits)."""
        sizing = {**self.config["sizing"], **spec.get("sizing", {})}
        if sizing.get("n_fibers"):
            return int(sizing["n_fibers"])
        free = fibers_to_fill(phi, self._box_side(spec, rp, sizing), rp, int(sizing.get("n_min", 1)))
        if init not in LATTICE_KINDS:
            return free
        n, why = self._lattice_n(spec, rp, phi, LATTICE_KINDS[init])
        if n is None:
            self.warnings.append(f"phi = {phi:g} at r_p = {rp:g}: {why}; that simulation will fail at its start")
            return free
        return n

    def _box_side(self, spec: dict, rp: float, sizing: dict) -> float:
        """Smallest cubic box side: box_min_L fiber lengths, and twice the image reach (fiberpipe.sizing)."""
        it = {**DEFAULTS["interaction"], **self.interaction(spec)}
        skin = float({**DEFAULTS["neighbour"], **self.config["scene"].get("neighbour", {})}["skin"])
        return minimum_box_side(rp, float(sizing["box_min_L"]), float(it["cutoff"]), skin)

    def _lattice_n(self, spec: dict, rp: float, phi: float, kind: str) -> tuple[int | None, str]:
        """(N, "") of the smallest box that holds a ``kind`` lattice start at phi (the smallest box first, then
        whole numbers of lattice pitches: the transverse rows must fit too), or (None, why) if none does."""
        sizing = {**self.config["sizing"], **spec.get("sizing", {})}
        side, v = self._box_side(spec, rp, sizing), fiber_volume(rp)
        pitch = 2.0 * rp + 2.0 + LATTICE_GAP
        first = math.ceil(side / pitch - 1e-9)
        why = ""
        for target in [side] + [k * pitch * 1.002 for k in range(first, first + 3)]:
            n = fibers_to_fill(phi, target, rp, int(sizing.get("n_min", 1)))
            real_side = (n * v / phi) ** (1.0 / 3.0)
            try:
                lattice_gap(n, [real_side] * 3, rp, kind)  # the denser gaps where LATTICE_GAP does not fit
                return n, ""
            except InitialisationError as err:
                why = str(err)
        return None, why

    def init_for(self, spec: dict, rp: float, phi: float) -> str:
        """``init: auto``: random addition up to random_init_max_phi, above it the thesis's rectangular lattice,
        or the hexagonal one where the rectangular lattice cannot hold phi."""
        init = spec.get("init", "auto")
        if init != "auto":
            return init
        if phi <= float(self.config["random_init_max_phi"]):
            return "random"
        return "lattice" if self._lattice_n(spec, rp, phi, "rectangular")[0] is not None else "hexagonal"

    def add_point(self, spec: dict, rp: float, phi: float, pe: float, *, init: str | None = None,
                  parent_point: str | None = None, t_end: float | None = None, frames: int | None = None,
                  tag: str = "", mass: float = 0.0) -> str:
        """Register a point (all seeds) and return its name. ``mass`` > 0: the inertial model of appendix A (scene
        key ``mass``, m* of Eq. A.8), also in the name (``_m0.01``) and the point's metadata."""
        rp, phi, pe = sig(rp), sig(phi), sig(pe)
        init = init or (f"from:{parent_point}" if parent_point else self.init_for(spec, rp, phi))
        dt = self.timestep(spec, rp, pe, mass)
        t_end = float(t_end if t_end is not None else self.duration(spec, pe))
        n_frames = int(frames or spec.get("frames", self.config["frames"]))
        n_steps = max(1, math.ceil(t_end / dt - 1e-9))
        every = max(1, math.ceil(n_steps / n_frames - 1e-9))
        n_steps = every * max(1, math.ceil(n_steps / every - 1e-9))  # frames at 0, every, ..., n_steps
        series_every = max(1, n_steps // int(self.config["series_points"]))
        if parent_point:  # same fibers and box as the run it continues
            n = int(self.point_meta[parent_point]["n_fibers"])
        else:
            n = int(spec.get("n_fibers") or self.n_fibers(spec, rp, phi, init))
        base = copy.deepcopy(self.config["scene"])
        base["interaction"] = self.interaction(spec)
        scene = {
            **base,
            "aspect_ratio": rp,
            "n_fibers": n,
            "volume_fraction": phi,
            "peclet": pe,
            "brownian": True,
            "dt": dt,
            "t_end": float(f"{n_steps * dt:.12g}"),
            "output": {"every": float(f"{every * dt:.12g}"), "series_every": int(series_every)},
            "replicas": 1,
            "backend": self.config["backend"],
            "precision": self.config["precision"],
        }
        if spec.get("allow_small_box"):
            scene["allow_small_box"] = True
        integrator = self.integrator(spec, pe, mass)
        if parent_point and integrator == "ab2" and self.point_meta[parent_point]["integrator"] == "split":
            self.warnings.append(f"r_p = {fmt(rp)}, phi = {fmt(phi)}, Pe = {fmt(pe)}: AB2 continues a split run, whose"
                                 " contacts overlap more than AB2 takes at its step (measured: a runaway overlap at the"
                                 " 2nd step); give that figure `integrator: split`")
        scene.pop("integrator", None)  # scene.integrator of the config: each figure's own, AB2 left implicit
        if integrator != "ab2":  # the scene key `integrator`, in the name and hash too
            scene["integrator"] = integrator
            tag += f"_{integrator}"
        if spec.get("stress", "thesis") != "thesis":  # the stress model (scene key `stress`); in the name and hash
            scene["stress"] = spec["stress"]
            tag += f"_{spec['stress']}"
        if base["interaction"].get("units", "thesis") != "thesis":  # interaction.units: thermal, in the name too
            tag += f"_{base['interaction']['units']}"
        if mass:
            scene["mass"] = sig(mass)
            tag += f"_m{fmt(sig(mass))}"  # every rigid backend runs the inertial model (docs/simulator.md)
        key = {k: v for k, v in scene.items() if k not in ("backend", "precision")}
        key["init"] = init
        init_word = "from" if parent_point else init
        point = f"rp{fmt(rp)}_phi{fmt(phi)}_pe{fmt(pe)}_{init_word}{tag}-{short_hash(key)}"
        meta = {
            "aspect_ratio": rp, "volume_fraction": phi, "reduced_volume_fraction": sig(phi / close_packing(rp)),
            "peclet": pe, "n_fibers": n, "dt": dt, "t_end": scene["t_end"], "frame_every": scene["output"]["every"],
            "init": init, "time_unit": "1/D_R" if pe < LOW_PECLET else "1/shear rate",
            "f_rep": base["interaction"]["f_rep"], "a_rep": base["interaction"]["a_rep"],
            "seeds": self.seeds(spec), "parent": parent_point, "stress": scene.get("stress", "thesis"),
            "integrator": scene.get("integrator", "ab2"),
            **({"mass": sig(mass)} if mass else {}),
        }
        return self.register_point(point, {**scene, "init": init}, meta, meta["seeds"], parent_point)

    def seeds(self, spec: dict) -> list[int]:
        """The seeds of a figure's points: the figure's own ``seeds`` where it sets them, else the config's."""
        return [int(s) for s in spec.get("seeds", self.config["seeds"])]

    def register_point(self, point: str, scene: dict, meta: dict, seeds, parent_point: str | None = None) -> str:
        """Register ``point`` (its metadata and one simulation of ``scene`` per seed); a point that exists gains the
        seeds it lacks, so a point shared by figures runs the union of their seeds and each figure plots all of them.
        With ``parent_point`` each simulation starts from the last frame of that point's run of the same seed."""
        if point not in self.points:
            self.points[point] = []
            self.point_meta[point] = meta
        meta = self.point_meta[point]
        for seed in seeds:
            name = f"{point}_s{seed}"
            if name in self.sims:
                continue
            sc = {**scene, "seed": int(seed), "title": f"{point} seed {seed}"}
            parent = f"{parent_point}_s{seed}" if parent_point else None
            if parent:
                if parent not in self.sims:
                    raise ValueError(f"point {point}: seed {seed} continues {parent}, which no figure registers")
                sc["init"] = self.traj(parent)
            self.sims[name] = Sim(name, point, sc, parent, meta)
            self.points[point].append(name)
        meta["seeds"] = list(dict.fromkeys([*meta.get("seeds", []), *(int(s) for s in seeds)]))
        return point

    def trajs(self, point: str) -> list[str]:
        return [self.traj(s) for s in self.points[point]]

    # ---- analysis parameters ------------------------------------------------------------------------
    def analysis_args(self, point: str, kind: str) -> list[str]:
        """Command-line parameters of ``fiberpipe analyze KIND`` for one point (from the config and the scene)."""
        meta = self.point_meta[point]
        a = self.config["analysis"].get(kind, {})
        if "analysis" in meta:  # chapter-4 points carry their windows and parameters per kind (fiberplan_flexible)
            return cli_args({**meta["analysis"][kind], **a.get("params", {})})
        t_end, every = meta["t_end"], meta["frame_every"]

        def snap(x):  # a time on the frame grid
            return float(f"{round(x / every) * every:.12g}")

        args: dict[str, object] = {}
        if kind == "diffusion":
            start = snap(a["start_fraction"] * t_end)
            args["start"] = start
            args["max_lag"] = snap(a["max_lag_fraction"] * (t_end - start))
        else:  # block statistics from start_fraction to the end, in `blocks` blocks
            start = snap(a["start_fraction"] * t_end)
            args["start"] = start
            args["block"] = sig((t_end - start) / int(a["blocks"]) * (1 - 1e-9), 9)
        args.update(a.get("params", {}))
        return cli_args(args)

    # ---- summary ------------------------------------------------------------------------------------
    def cost(self) -> dict:
        """Fiber-steps and steps of every simulation (for resources and the docs; fiberpipe.cost per figure)."""
        return {n: {"steps": s.n_steps, "fiber_steps": s.n_steps * s.scene["n_fibers"]} for n, s in self.sims.items()}

    def scale_note(self, points) -> str:
        """One line stating the scale of a figure's simulations."""
        m = [self.point_meta[p] for p in points]
        ns = sorted({x["n_fibers"] for x in m})
        dts = sorted({x["dt"] for x in m})
        ts = sorted({x["t_end"] for x in m})
        laws = sorted({(x["f_rep"], x["a_rep"]) for x in m if "f_rep" in x})
        rng = lambda v: fmt(v[0]) if len(v) == 1 else f"{fmt(v[0])}-{fmt(v[-1])}"
        law = "; ".join(f"f_rep = {fmt(f)}, a_rep = {fmt(a)}" for f, a in laws)
        used = {x.get("integrator", "ab2") for x in m}
        where = f" at Pe <= {fmt(SPLIT_MEASURED_MAX_PECLET)} and ab2 above" if used == {"ab2", "split"} else ""
        split = "" if "split" not in used else (
            f", integrator split{where} (dt at half its stability law; measured within 2 s.e. of AB2 at its converged dt"
            f" on {SPLIT_MEASURED_RANGE}, not to 1 %; docs/speed_accuracy.md)")
        return (f"{self.config['label']} scale: N = {rng(ns)}, dt* = {rng(dts)}, t* = {rng(ts)}, "
                f"{law}, seeds = {rng(sorted({len(x['seeds']) for x in m}))}, backend = {self.config['backend']}{split}")




# ---- figure inputs ------------------------------------------------------------------------------------------------
OVERRIDABLE = ("init", "interaction", "duration", "timestep", "frames")
"""Keys a figure's ``point_overrides`` entry may set for the point of its volume fraction."""


def point_spec(spec: dict, phi: float) -> dict:
    """The spec of the point at volume fraction ``phi``: ``spec`` updated by the ``point_overrides`` entry with
    that ``volume_fraction`` (e.g. the solid of Figs. 3.3-3.5: a hexagonal start and a stiffer repulsion)."""
    match = [o for o in spec.get("point_overrides", []) if math.isclose(o["volume_fraction"], phi, rel_tol=1e-9)]
    if not match:
        return spec
    return {**spec, **{k: v for k, v in match[0].items() if k in OVERRIDABLE}}


def row(plan: Plan, point: str, kinds, *, traj: bool = False, **columns) -> dict:
    """The input row of one plotted point: its parameters (point_meta), ``columns`` (what groups it in its figure),
    the analysis files of ``kinds`` and, with ``traj``, the trajectory of its first seed (snapshots)."""
    out = {"point": point, **plan.point_meta[point], **columns, "files": {k: plan.analysis(point, k) for k in kinds}}
    if traj:
        out["traj"] = plan.trajs(point)[0]
    return out


def figure_input(title: str, scale: str, points: list[dict], **options) -> dict:
    """What a figure plots: its title, the scale line, its rows (:func:`row`) and its plain ``options``."""
    return {"title": title, "scale": scale, "points": points, "options": options}
