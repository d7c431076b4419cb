"""Plan of the workflow: which simulations, analyses and figures a config asks for (chapter 4: fiberplan_flexible).

Python without Snakemake (it uses fiberpipe's lattice geometry), so that the Snakefile, the tests and the docs share one source of truth.

* A **point** is a scene without its seed; a **simulation** is a point plus one seed. Both are named by their
  readable parameters plus a short hash of the complete scene, e.g.
  ``rp5_phi0.45_pe0_lattice-3fa2c1`` (point) and ``rp5_phi0.45_pe0_lattice-3fa2c1_s1`` (simulation), so a scene
  that two figures ask for is one simulation, and any change of a scene value gives a new name (never a stale
  trajectory under an old name).
* The time step follows the stability rule measured for the explicit AB2 scheme (config/README.md):
  dt = courant / (a_rep^2 r_p^2 D_R*), D_R* = 1 at rest or for Pe < 1e-2 (t_s = 1/D_R) and 1/Pe otherwise
  (t_s = 1/shear rate), capped at dt_max and rounded down to two significant digits; ``timestep.dt`` fixes it.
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
from fiberpipe.physics.resistance import resistance_functions
from fiberpipe.scene import ROTATIONAL_TIME_SCALE_BELOW_PECLET, fiber_volume, thermal_force_unit
from fiberpipe.step_laws import planned_dt, round_down_one_digit, stability_law

LOW_PECLET = ROTATIONAL_TIME_SCALE_BELOW_PECLET
"""Below this Pe the engine's time unit is 1/D_R (Eq. 3.6; the scene's rule, fiberpipe.scene)."""
KINDS = ("stress", "order", "pairs", "hexatic", "diffusion", "phase", "clusters", "segregation", "elastic")


def sig(x: float, digits: int = 3) -> float:
    """x rounded to ``digits`` significant digits (stable names and hashes)."""
    if x == 0:
        return 0.0
    return float(f"{x:.{digits}g}")


def floor2(x: float) -> float:
    """x rounded down to two significant digits (3.94e-5 -> 3.9e-5)."""
    e = math.floor(math.log10(x)) - 1
    return float(f"{math.floor(x / 10.0**e * (1 + 1e-12)) * 10.0**e:.2g}")


def fmt(x: float) -> str:
    return f"{x:g}".replace("+", "")


def short_hash(obj) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:6]


def rotational_diffusivity(pe: float) -> float:
    """D_R* of an isolated fibre in the scene's time unit."""
    return 1.0 if pe < LOW_PECLET else 1.0 / pe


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
    ``figures``: figure id -> spec (inputs + what to plot)."""

    def __init__(self, config: dict, results: str = "results"):
        self.config = config
        self.results = results.rstrip("/")
        self.sims: dict[str, Sim] = {}
        self.points: dict[str, list[str]] = {}
        self.point_meta: dict[str, dict] = {}
        self.analyses: set[tuple[str, str]] = set()
        self.figures: dict[str, dict] = {}
        self.warnings: list[str] = []
        self.shared: dict[str, object] = {}  # state that the builders of several figures share (fiberplan_flexible)
        for fig_id, builder in FIGURES.items():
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

        Members share everything but their seed and Pe (one time-scale regime: the scene's rule), are rigid, start from no
        other run's frame, and their trajectories do not exist yet: a finished simulation is never rerun, and a
        seed added later forms a batch of the new simulations only. Each member is the run of its own seed
        (``seed`` as a list, Scene.noise_key), so its trajectory does not depend on the batch it ran in.
        """
        spec = {"max_replicas": 1, "max_fibres": 10**9, **self.config.get("batch", {})}
        cap_r, cap_n = int(spec["max_replicas"]), int(spec["max_fibres"])
        if cap_r < 2:
            return
        groups: dict[str, list[str]] = {}
        for name, sim in self.sims.items():
            if sim.parent or sim.scene.get("model") == "flexible" or os.path.exists(self.traj(name)):
                continue  # linked fibres: one system per run on both backends (issue on the device step)
            sc = sim.scene
            key = {k: v for k, v in sc.items() if k not in ("seed", "peclet", "title")}
            key["regime"] = float(sc.get("peclet", 0.0)) < LOW_PECLET
            groups.setdefault(short_hash(key), []).append(name)
        for members in groups.values():
            n = int(self.sims[members[0]].scene["n_fibers"])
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
        """The scene of a batch: its members' common scene with one seed and one Pe per replica."""
        members = [self.sims[m].scene for m in self.batches[batch]]
        scene = {k: v for k, v in members[0].items() if k != "title"}
        scene.update(replicas=len(members), seed=[int(m["seed"]) for m in members],
                     peclet=[float(m["peclet"]) for m in members], title=batch)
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

    def timestep(self, spec: dict, rp: float, pe: float, mass: float = 0.0) -> float:
        """dt of a point: ``rule: auto`` (fiberpipe.step_laws.planned_dt: half the measured stability law, within the
        accuracy ``tolerance``), a fixed ``dt`` (kept where it is inside the stability law; where it is not, half
        the law, named in the plan's warnings), or the Courant-type rule of the module docstring."""
        ts = {**self.config["timestep"], **spec.get("timestep", {})}
        it = self.interaction(spec)
        a, f = float(it["a_rep"]), float(it["f_rep"])
        if mass and ts.get("dt"):  # the inertial model's exact update (appendix A): the AB2 laws do not apply
            return float(ts["dt"])
        if ts.get("rule") == "auto":
            step = planned_dt(rp, pe, a, f, tolerance=float(ts.get("tolerance", 0.01)), dt_max=float(ts["dt_max"]))
            return step.dt
        if ts.get("dt"):
            dt = float(ts["dt"])
            limits = stability_law(rp, pe, a, f)
            if limits and dt > min(limits.values()):
                why = min(limits, key=limits.get)
                safe = round_down_one_digit(0.5 * limits[why])
                self.warnings.append(f"r_p = {fmt(rp)}, Pe = {fmt(pe)}: dt* = {fmt(dt)} is beyond the AB2 {why} limit"
                                     f" {limits[why]:.2g} (fiberpipe.step_laws.stability_law); its points use dt* = {fmt(safe)}")
                return safe
            return dt
        dt = float(ts["courant"]) / (a * a * rp * rp * rotational_diffusivity(pe))
        return floor2(min(dt, float(ts["dt_max"])))

    def duration(self, spec: dict, pe: float) -> float:
        d = {**self.config["duration"], **spec.get("duration", {})}
        if pe < LOW_PECLET:
            return float(d["t_rest"])
        strain = pe * float(d["t_rest"])  # the same time in units of 1/D_R as a scene at rest
        if pe >= float(d.get("strain_min_from_pe", 1.0)):
            strain = max(strain, float(d["strain_min"]))
        return float(min(strain, float(d["strain_max"])))

    def n_fibers(self, spec: dict, rp: float, phi: float, init: str) -> int:
        """N for a cubic box of at least box_min_L fibre lengths that also fits the neighbour reach. For a lattice
        start (init lattice or hexagonal) that does not fit that box, the side is raised to a whole number of
        lattice pitches L + 2 b + gap (fiberpipe.engine.initial.lattice_shape decides what fits)."""
        sizing = {**self.config["sizing"], **spec.get("sizing", {})}
        if sizing.get("n_fibers"):
            return int(sizing["n_fibers"])
        side = self._box_side(spec, rp, sizing)
        n_min = int(sizing.get("n_min", 1))
        free = max(math.ceil(phi * side**3 / fiber_volume(rp) * 1.0005), n_min)
        if init not in LATTICE_KINDS:
            return free
        n, why = self._lattice_n(spec, rp, phi, LATTICE_KINDS[init])
        if n is None:
            self.warnings.append(f"phi = {phi:g} at r_p = {rp:g}: {why}; that simulation will fail at its start")
            return free
        return n

    def _box_side(self, spec: dict, rp: float, sizing: dict) -> float:
        """Smallest cubic box side: box_min_L fibre lengths, and twice the neighbour reach."""
        it = self.interaction(spec)
        skin = float(self.config["scene"].get("neighbour", {}).get("skin", 2.0))
        reach = 2.0 * (2.0 * rp + 2.0 + float(it.get("cutoff", 0.66)) + skin) * 1.001
        return max(float(sizing["box_min_L"]) * 2.0 * rp, reach)

    def _lattice_n(self, spec: dict, rp: float, phi: float, kind: str) -> tuple[int | None, str]:
        """(N, "") of the smallest box that holds a ``kind`` lattice start at phi (the smallest box first, then
        whole numbers of lattice pitches: the transverse rows must fit too), or (None, why) if none does."""
        sizing = {**self.config["sizing"], **spec.get("sizing", {})}
        side, v = self._box_side(spec, rp, sizing), fiber_volume(rp)
        pitch = 2.0 * rp + 2.0 + LATTICE_GAP
        first = math.ceil(side / pitch - 1e-9)
        why = ""
        for target in [side] + [k * pitch * 1.002 for k in range(first, first + 3)]:
            n = max(math.ceil(phi * target**3 / v * 1.0005), int(sizing.get("n_min", 1)))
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
        if parent_point:  # same fibres and box as the run it continues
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
            "seeds": list(self.config["seeds"]), "parent": parent_point, "stress": scene.get("stress", "thesis"),
            **({"mass": sig(mass)} if mass else {}),
        }
        return self.register_point(point, {**scene, "init": init}, meta, self.config["seeds"], parent_point)

    def register_point(self, point: str, scene: dict, meta: dict, seeds, parent_point: str | None = None) -> str:
        """Register ``point`` (its metadata and one simulation of ``scene`` per seed) unless it exists; with
        ``parent_point`` each simulation starts from the last frame of that point's run of the same seed."""
        if point not in self.points:
            self.points[point] = []
            self.point_meta[point] = meta
            for seed in seeds:
                name = f"{point}_s{seed}"
                sc = {**scene, "seed": int(seed), "title": f"{point} seed {seed}"}
                parent = f"{parent_point}_s{seed}" if parent_point else None
                if parent:
                    sc["init"] = self.traj(parent)
                self.sims[name] = Sim(name, point, sc, parent, meta)
                self.points[point].append(name)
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
        """Fibre-steps and steps of every simulation (for resources and the docs; fiberpipe.cost per figure)."""
        return {n: {"steps": s.n_steps, "fibre_steps": s.n_steps * s.scene["n_fibers"]} for n, s in self.sims.items()}

    def scale_note(self, points) -> str:
        """One line stating the scale of a figure's simulations."""
        m = [self.point_meta[p] for p in points]
        ns = sorted({x["n_fibers"] for x in m})
        dts = sorted({x["dt"] for x in m})
        ts = sorted({x["t_end"] for x in m})
        laws = sorted({(x["f_rep"], x["a_rep"]) for x in m if "f_rep" in x})
        rng = lambda v: fmt(v[0]) if len(v) == 1 else f"{fmt(v[0])}-{fmt(v[-1])}"
        law = "; ".join(f"f_rep = {fmt(f)}, a_rep = {fmt(a)}" for f, a in laws)
        return (f"{self.config['label']} scale: N = {rng(ns)}, dt* = {rng(dts)}, t* = {rng(ts)}, "
                f"{law}, seeds = {len(self.config['seeds'])}, backend = {self.config['backend']}")


# ---- figures --------------------------------------------------------------------------------------------
OVERRIDABLE = ("init", "interaction", "duration", "timestep", "frames")
"""Keys a figure's ``point_overrides`` entry may set for the point of its volume fraction."""


def point_spec(spec: dict, phi: float) -> dict:
    """The spec of the point at volume fraction ``phi``: ``spec`` updated by the ``point_overrides`` entry with
    that ``volume_fraction`` (e.g. the solid of Figs. 3.3-3.5: a hexagonal start and a stiffer repulsion)."""
    match = [o for o in spec.get("point_overrides", []) if math.isclose(o["volume_fraction"], phi, rel_tol=1e-9)]
    if not match:
        return spec
    return {**spec, **{k: v for k, v in match[0].items() if k in OVERRIDABLE}}


def _rows(plan: Plan, points, kinds) -> list[dict]:
    return [{"point": p, **plan.point_meta[p], "files": {k: plan.analysis(p, k) for k in kinds}} for p in points]


def fig3_2(plan: Plan, spec: dict) -> dict:
    rp = spec["aspect_ratio"]
    pts = [plan.add_point(spec, rp, phi, 0.0) for phi in spec["volume_fraction"]]
    return {"title": f"Fig. 3.2: D_T*, D_R* vs phi (r_p = {fmt(rp)})", "points": _rows(plan, pts, ["diffusion", "order"]),
            "scale": plan.scale_note(pts)}


def fig3_3(plan: Plan, spec: dict) -> dict:
    rp = spec["aspect_ratio"]
    pts = [plan.add_point(point_spec(spec, phi), rp, phi, 0.0) for phi in spec["volume_fraction"]]
    rows = _rows(plan, pts, ["phase"])
    for r in rows:
        r["traj"] = plan.trajs(r["point"])[0]
    return {"title": f"Fig. 3.3: snapshots of the four phases (r_p = {fmt(rp)})", "points": rows,
            "labels": spec.get("labels", []), "scale": plan.scale_note(pts)}


def fig3_4(plan: Plan, spec: dict) -> dict:
    rp = spec["aspect_ratio"]
    pts = [plan.add_point(point_spec(spec, phi), rp, phi, 0.0) for phi in spec["volume_fraction"]]
    return {"title": f"Fig. 3.4: g_par, g_perp, f(theta) (r_p = {fmt(rp)})",
            "points": _rows(plan, pts, ["pairs", "hexatic", "order", "phase"]), "labels": spec.get("labels", []),
            "scale": plan.scale_note(pts)}


def fig3_5(plan: Plan, spec: dict) -> dict:
    pts = []
    for g in spec["grid"]:
        rp = g["aspect_ratio"]
        phis = list(g.get("volume_fraction", []))
        phis += [x * close_packing(rp) for x in g.get("reduced_volume_fraction", [])]
        pts += [plan.add_point(point_spec({**spec, **g}, phi), rp, phi, 0.0) for phi in phis]
    return {"title": "Fig. 3.5: phase map phi* vs r_p", "points": _rows(plan, pts, ["phase"]),
            "scale": plan.scale_note(pts)}


def fig3_6(plan: Plan, spec: dict) -> dict:
    panels, allp = [], []
    for panel in spec["panels"]:
        pts = [plan.add_point(spec, panel["aspect_ratio"], panel["volume_fraction"], pe) for pe in spec["peclet"]]
        allp += pts
        panels.append({"label": panel.get("label", ""), "thesis": panel.get("thesis", ""),
                       "aspect_ratio": panel["aspect_ratio"], "volume_fraction": panel["volume_fraction"],
                       "points": _rows(plan, pts, ["stress"])})
    return {"title": "Fig. 3.6: <S> and eta_r vs Pe", "panels": panels, "scale": plan.scale_note(allp)}


def fig3_6_spheroid(plan: Plan, spec: dict) -> dict:
    """The twin of Fig. 3.6: the same points with the thesis's stress model and with the spheroid's (``stress``)."""
    forms = {form: fig3_6(plan, {**spec, "stress": form})["panels"] for form in ("thesis", "spheroid")}
    pts = [r["point"] for panels in forms.values() for panel in panels for r in panel["points"]]
    return {"title": "Fig. 3.6 twin: eta_r vs Pe, stress: thesis and stress: spheroid", "forms": forms,
            "scale": plan.scale_note(pts)}


def fig3_6_thermal(plan: Plan, spec: dict) -> dict:
    """The twin of Fig. 3.6 with the repulsion held fixed in k_B T / b (``interaction.units: thermal``) beside the
    thesis's law (fig3_6's points). Per panel the law's f_rep, f_att at t_s = 1/D_R, where the two laws are the same
    (Pe < 1e-2 and Pe = 1: those points are fig3_6's simulations), in k_B T / b (fiberpipe.scene.thermal_force_unit),
    at the Pe of ``thermal_peclet`` (default fig3_6's)."""
    thesis = fig3_6(plan, spec)["panels"]
    law = plan.interaction(spec)
    thermal = []
    for panel in spec["panels"]:
        rp = float(panel["aspect_ratio"])
        unit = thermal_force_unit(rp, resistance_functions(rp).Y_C, 1.0)
        held = {**spec.get("interaction", {}), "units": "thermal", "f_rep": sig(float(law["f_rep"]) / unit, 9),
                "f_att": sig(float(law.get("f_att", 0.0)) / unit, 9)}
        same = lambda pe: pe < LOW_PECLET or pe == 1.0  # noqa: E731  (t_s = 1/D_R: the same law in both units)
        pes = [float(pe) for pe in spec.get("thermal_peclet", spec["peclet"])]
        pts = [plan.add_point(spec if same(pe) else {**spec, "interaction": held}, rp, panel["volume_fraction"], pe) for pe in pes]
        thermal.append({**{k: panel.get(k, "") for k in ("label", "thesis")}, "aspect_ratio": rp,
                        "volume_fraction": panel["volume_fraction"], "f_rep_thermal": held["f_rep"], "points": _rows(plan, pts, ["stress"])})
    pts = [r["point"] for panels in (thesis, thermal) for panel in panels for r in panel["points"]]
    return {"title": "Fig. 3.6 twin: eta_r and <S> vs Pe, interaction.units: thesis and thermal",
            "forms": {"thesis": thesis, "thermal": thermal}, "scale": plan.scale_note(pts)}


def fig3_7(plan: Plan, spec: dict) -> dict:
    rp, curves, allp = spec["aspect_ratio"], [], []
    for pe in spec["peclet"]:
        pts = [plan.add_point(spec, rp, phi, pe) for phi in spec["volume_fraction"]]
        allp += pts
        curves.append({"peclet": pe, "points": _rows(plan, pts, ["stress"])})
    return {"title": f"Fig. 3.7: eta_r and <S> vs phi (r_p = {fmt(rp)})", "curves": curves, "scale": plan.scale_note(allp)}


def fig3_7_spheroid(plan: Plan, spec: dict) -> dict:
    """The twin of Fig. 3.7: the same points with the thesis's stress model and with the spheroid's (``stress``)."""
    forms = {form: fig3_7(plan, {**spec, "stress": form})["curves"] for form in ("thesis", "spheroid")}
    pts = [r["point"] for curves in forms.values() for c in curves for r in c["points"]]
    return {"title": "Fig. 3.7 twin: eta_r vs phi, stress: thesis and stress: spheroid", "forms": forms,
            "scale": plan.scale_note(pts)}


def fig3_8(plan: Plan, spec: dict) -> dict:
    p = plan.add_point(spec, spec["aspect_ratio"], spec["volume_fraction"], spec["peclet"])
    row = _rows(plan, [p], ["stress"])[0]
    row["traj"] = plan.trajs(p)[0]
    return {"title": "Fig. 3.8: transient <S> and eta_r at high Pe", "point": row, "block_strain": spec.get("block_strain", 1.0),
            "snapshot_strains": spec.get("snapshot_strains", []), "scale": plan.scale_note([p])}


def _nematic(plan: Plan, spec: dict):
    rp = spec["aspect_ratio"]
    rest = {phi: plan.add_point(spec, rp, phi, 0.0, init=spec.get("rest_init", "lattice"),
                                t_end=spec.get("rest_t_end")) for phi in spec["volume_fraction"]}
    shear_spec = {**spec, "duration": spec.get("shear_duration", {})}
    sheared = {(phi, pe): plan.add_point(shear_spec, rp, phi, pe, parent_point=rest[phi], frames=spec.get("shear_frames"))
               for phi in spec["volume_fraction"] for pe in spec["peclet"]}
    return rest, sheared


def fig3_9(plan: Plan, spec: dict) -> dict:
    rest, _ = _nematic(plan, spec)
    rows = _rows(plan, list(rest.values()), ["order"])
    for r in rows:
        r["traj"] = plan.trajs(r["point"])[0]
    return {"title": "Fig. 3.9: nematic-at-rest suspensions", "points": rows, "scale": plan.scale_note(list(rest.values()))}


def _fig3_10_11(plan: Plan, spec: dict, which: int, fig: str) -> dict:
    _, sheared = _nematic(plan, spec)
    phi = spec["volume_fraction"][which]
    pts = [sheared[(phi, pe)] for pe in spec["peclet"]]
    rows = _rows(plan, pts, [])
    for r in rows:
        r["traj"] = plan.trajs(r["point"])[0]
    return {"title": f"Fig. {fig}: snapshots under shear, phi = {fmt(phi)}", "points": rows,
            "snapshots": spec.get("snapshots", 5), "scale": plan.scale_note(pts)}


def fig3_10(plan, spec):
    return _fig3_10_11(plan, spec, 0, "3.10")


def fig3_11(plan, spec):
    return _fig3_10_11(plan, spec, 1, "3.11")


def fig3_12(plan: Plan, spec: dict) -> dict:
    _, sheared = _nematic(plan, spec)
    curves = [{"volume_fraction": phi, "peclet": pe, **_rows(plan, [p], ["stress"])[0]} for (phi, pe), p in sheared.items()]
    return {"title": "Fig. 3.12: transient rheology of nematic-at-rest suspensions", "curves": curves,
            "peclet": spec["peclet"], "volume_fraction": spec["volume_fraction"], "block_strain": spec.get("block_strain"),
            "scale": plan.scale_note(list(sheared.values()))}


# ---- appendix A: the inertial model ----------------------------------------------------------------------
def volume_fraction_from_nL3(rp: float, nL3: float) -> float:
    """phi of the number density nL^3 (Eq. 2.122, L = 2 r_p b): phi = n v_fib (Eq. 2.121)."""
    return nL3 * fiber_volume(rp) / (2.0 * rp) ** 3


def _diffusion_rows(plan: Plan, points) -> list[dict]:
    """Diffusion rows with the number density nL^3 of each point's (rounded) phi."""
    rows = _rows(plan, points, ["diffusion"])
    for r in rows:
        r["nL3"] = sig(r["volume_fraction"] / volume_fraction_from_nL3(r["aspect_ratio"], 1.0))
    return rows


def figA_1(plan: Plan, spec: dict) -> dict:
    """Isolated (dilute) fibres at rest: the inertial model over m*, and the inertialess run of the same scene."""
    rp, spec = spec["aspect_ratio"], {"init": "random", **spec}
    phi = volume_fraction_from_nL3(rp, spec["nL3"])
    ref = plan.add_point(spec, rp, phi, 0.0)
    pts = [plan.add_point(spec, rp, phi, 0.0, mass=m) for m in spec["mass"]]
    return {"title": f"Fig. A.1: D_T*, D_R* vs m* (r_p = {fmt(rp)}, nL^3 = {fmt(spec['nL3'])})",
            "points": _diffusion_rows(plan, pts), "inertialess": _diffusion_rows(plan, [ref])[0],
            "scale": plan.scale_note(pts + [ref])}


def figA_2(plan: Plan, spec: dict) -> dict:
    """D_T*, D_R* against nL^3, inertial (one m*) and inertialess, random starts at rest."""
    rp, m, spec = spec["aspect_ratio"], spec["mass"], {"init": "random", **spec}
    phis = [volume_fraction_from_nL3(rp, x) for x in spec["nL3"]]
    inertial = [plan.add_point(spec, rp, phi, 0.0, mass=m) for phi in phis]
    inertialess = [plan.add_point(spec, rp, phi, 0.0) for phi in phis]
    return {"title": f"Fig. A.2: D_T*, D_R* vs nL^3, inertial (m* = {fmt(m)}) and inertialess (r_p = {fmt(rp)})",
            "mass": m, "inertial": _diffusion_rows(plan, inertial), "inertialess": _diffusion_rows(plan, inertialess),
            "scale": plan.scale_note(inertial + inertialess)}


FIGURES = {
    "fig3_2": fig3_2, "fig3_3": fig3_3, "fig3_4": fig3_4, "fig3_5": fig3_5, "fig3_6": fig3_6,
    "fig3_6_spheroid": fig3_6_spheroid, "fig3_6_thermal": fig3_6_thermal, "fig3_7": fig3_7,
    "fig3_7_spheroid": fig3_7_spheroid,
    "fig3_8": fig3_8, "fig3_9": fig3_9, "fig3_10": fig3_10, "fig3_11": fig3_11, "fig3_12": fig3_12,
    "figA_1": figA_1, "figA_2": figA_2,
}
"""Figure id -> builder. Figs. 3.9-3.12 share one config entry, ``nematic`` (see ``expand_config``)."""

from fiberplan_flexible import FIGURES as CHAPTER4_FIGURES  # noqa: E402  (it imports the helpers above)

FIGURES.update(CHAPTER4_FIGURES)  # Figs. 4.3-4.10 share ``chapter4``


def expand_config(config: dict) -> dict:
    """Copy the shared ``figures.nematic`` entry onto fig3_9 ... fig3_12, ``figures.phases`` onto fig3_3/3_4,
    ``figures.fig3_6`` / ``fig3_7`` onto their twins fig3_6_spheroid, fig3_6_thermal / fig3_7_spheroid and ``figures.chapter4`` onto fig4_3 ... fig4_10."""
    cfg = copy.deepcopy(config)
    figs = cfg.setdefault("figures", {})
    if "nematic" in figs:
        nem = figs.pop("nematic")
        for f in ("fig3_9", "fig3_10", "fig3_11", "fig3_12"):
            figs.setdefault(f, nem)
    if "phases" in figs:
        ph = figs.pop("phases")
        for f in ("fig3_3", "fig3_4"):
            figs.setdefault(f, ph)
    for twin in ("fig3_6", "fig3_7"):  # a twin plots its figure's points (and their spheroid twins)
        if f"{twin}_spheroid" in figs and twin in figs:
            figs[f"{twin}_spheroid"] = {**figs[twin], **figs[f"{twin}_spheroid"]}
    if "fig3_6_thermal" in figs and "fig3_6" in figs:  # the units twin plots fig3_6's points too
        figs["fig3_6_thermal"] = {**figs["fig3_6"], **figs["fig3_6_thermal"]}
    if "chapter4" in figs:
        ch4 = figs.pop("chapter4")
        for f in CHAPTER4_FIGURES:
            figs.setdefault(f, ch4)
    return cfg


def check_config(config: dict) -> None:
    """Cross-field rules the schema cannot state: strain_min <= strain_max (global and per figure) and one
    label per volume fraction. Raises ValueError naming the key."""
    entries = [("duration", config.get("duration", {}))] + [
        (f"figures.{f}.duration", spec.get("duration", {})) for f, spec in config.get("figures", {}).items()
        if isinstance(spec, dict)
    ]  # fmt: skip
    base = config.get("duration", {})
    for where, d in entries:
        d = {**base, **d}
        if "strain_min" in d and "strain_max" in d and float(d["strain_min"]) > float(d["strain_max"]):
            raise ValueError(f"{where}: strain_min = {d['strain_min']} must not exceed strain_max = {d['strain_max']}")
    for fig, spec in config.get("figures", {}).items():
        if isinstance(spec, dict) and spec.get("labels") is not None and isinstance(spec.get("volume_fraction"), list):
            if len(spec["labels"]) != len(spec["volume_fraction"]):
                raise ValueError(f"figures.{fig}.labels: {len(spec['labels'])} labels for"
                                 f" {len(spec['volume_fraction'])} volume fractions; give one label per volume fraction")


def validate_plan(plan: Plan) -> None:
    """Build and check every scene of every figure point with the simulator's own validator (fiberpipe.scene)
    and every analysis's parameters with the analysis runner's, before the first job. Raises ValueError naming
    the figure, the point and the key."""
    import warnings

    from fiberpipe.analysis.runner import parse_rest, validate
    from fiberpipe.scene import ConfigError, load_scene

    figures_of = {}
    for fig, spec in plan.figures.items():
        for point in _points_in(spec):
            figures_of.setdefault(point, set()).add(fig)
    for name, sim in plan.sims.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # allow_small_box notices: the plan warns about its own choices
            try:
                load_scene(sim.scene)
            except ConfigError as exc:
                figs = ", ".join(sorted(figures_of.get(sim.point, ()))) or "?"
                raise ValueError(f"figure {figs}, point {sim.point}: the scene is invalid: {exc}") from None
    for point, kind in sorted(plan.analyses):
        _, _, params = parse_rest(plan.analysis_args(point, kind))
        try:
            validate(kind, params)
        except ValueError as exc:
            figs = ", ".join(sorted(figures_of.get(point, ()))) or "?"
            raise ValueError(f"figure {figs}, point {point}: analysis '{kind}': {exc}") from None


def _points_in(x) -> set[str]:
    """Every point name a figure spec refers to (its rows' ``point`` entries, at any depth)."""
    found = set()
    if isinstance(x, dict):
        if isinstance(x.get("point"), str):
            found.add(x["point"])
        for v in x.values():
            found |= _points_in(v)
    elif isinstance(x, list):
        for v in x:
            found |= _points_in(v)
    return found


def build(config: dict, results: str = "results", *, validate_scenes: bool = True) -> Plan:
    """The plan of ``config``; with ``validate_scenes`` every scene and analysis is checked (validate_plan)."""
    check_config(config)  # as the user wrote it (figures.phases), then as expanded
    cfg = expand_config(config)
    check_config(cfg)
    plan = Plan(cfg, results)
    if validate_scenes:
        validate_plan(plan)
    return plan
