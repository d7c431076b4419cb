"""The flexible (linked-spherocylinder) model's scene schema: thesis Secs. 2.3, 2.14-2.15 and Ch. 4 (keys in
docs/flexible.md). Units as in scene.py, with l the *segment* half-length."""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

from .physics import flexible as flexible_physics
from .physics.forces import CONTACT_CUTOFF
from .physics.geometry import CYLINDER_CLOSE_PACKING, image_reach
from .physics.resistance import ResistanceFunctions, resistance_functions
from .scene_common import (MAX_ASPECT_RATIO, MAX_FIBERS, MAX_REPLICAS, ConfigError, Interaction, SceneRun,
                           box_sides, fiber_volume, first_unknown, merge_config, number, per_replica_numbers, replica_seeds,
                           run_length)

FLEXIBLE_DEFAULTS: dict[str, Any] = {
    "model": "flexible",
    "aspect_ratio": 75.0,
    "segments": 5,
    "bend_angle": 0.6,
    "twist_angle": 0.0,
    "stiffness": 0.05,
    "friction": 0.0,
    "friction_iterations": 1,
    "attraction": 0.0,
    "cutoffs": {"friction": 0.33, "normal": CONTACT_CUTOFF},
    "interaction": {"f_rep": 150.0, "a_rep": 20.0, "a_att": 35.0, "overlap_cap": None},
    "protocol": {"kind": "none"},
    "n_fibers": 1280,
    "volume_fraction": 0.003,
    "box": None,
    "shear_rate": 1.0,
    "brownian": False,
    "dt": 1.0e-4,
    "t_end": 1.0,
    "output": {"every": 0.1, "series_every": 100},
    "seed": 1,
    "replicas": 1,
    "init": "random",
    "neighbour": {"skin": 2.0},
    "max_overlap": 0.6,
    "allow_small_box": False,
    "backend": "numpy",
    "precision": "float64",
    "title": "",
}
FLEXIBLE_KNOWN_SUB = {
    "output": {"every", "series_every"},
    "interaction": {"f_rep", "a_rep", "a_att", "overlap_cap"},
    "cutoffs": {"friction", "normal"},
    "neighbour": {"skin"},
}
PROTOCOL_KEYS = {"none": {"kind", "rest_from"}, "dry_rehydrate": {"kind", "t", "alpha", "beta", "ratio", "box_every", "allow_box_jumps"}}
PROTOCOL_DEFAULTS = {"alpha": 0.9995, "beta": 0.9995, "ratio": 4.0, "box_every": 0.1, "rest_from": None}
FLEXIBLE_MIN_BOX_FIBER_LENGTHS = 2.3
"""Ch. 4: box sides are at least 2.3 L, even at Phi_max."""


@dataclass(frozen=True)
class FlexibleScene(SceneRun):
    """A validated linked-spherocylinder scene (non-Brownian, t_s = 1/shear rate) with its derived constants.

    ``aspect_ratio`` is the whole fiber's r_p = L/D; each of the ``segments`` segments has r_ps = r_p / segments
    (half-length l = r_ps b). Forces are in F_s = 6 pi eta0 b l / t_s and torques in T_s = 8 pi eta0 l^3 / t_s
    with the *segment* half-length l (Sec. 2.12). ``box`` is the initial box (Phi_min for dry-rehydrate runs).
    """

    segments: int
    bend_angle: float
    twist_angle: float
    stiffness: float
    frictions: tuple[float, ...]  # mu per replica (``friction``: a number or one per replica)
    friction_iterations: int  # 1: Switzer's two-step approximation (Eqs. 2.92-2.93); more: fixed-point passes
    attractions: tuple[float, ...]  # A_N per replica (``attraction``: a number or one per replica)
    friction_cutoff: float
    normal_cutoff: float
    f_rep: float
    a_rep: float
    a_att: float
    overlap_cap: float | None  # centre-line distance (b) below which the normal force is frozen (the thesis code's over_cut)
    protocol: Any  # engine.protocol.Protocol
    shear_rate: float
    resistance: ResistanceFunctions = field(repr=False)  # of one segment (r_e = 0.7 r_ps)
    replica_seeds: tuple[int, ...] = ()  # a list of seeds: each replica an independent run (noise_key)

    model = "flexible"  # its Model: fiberpipe.models.MODELS["flexible"]
    brownian = False
    mass = 0.0  # inertialess (read by code shared with the rigid model)
    PER_REPLICA_KEYS = ("friction", "attraction")

    def rebuilt(self, cfg: dict) -> "FlexibleScene":
        return build_flexible_scene(cfg)

    # ---- per-replica parameters --------------------------------------------------------------------------------
    def _shared(self, name: str, values: tuple[float, ...]) -> float:
        if len(set(values)) > 1:
            raise ValueError(f"the replicas of this scene differ in {name} ({', '.join(f'{v:g}' for v in values)});"
                             f" use scene.for_replica(r) for replica r's value")
        return values[0]

    @property
    def friction(self) -> float:
        """mu of Coulomb's rule (Sec. 2.14), shared by every replica (ValueError where they differ: ``for_replica``)."""
        return self._shared("friction", self.frictions)

    @property
    def attraction(self) -> float:
        """A_N of Eq. 4.4, shared by every replica (ValueError where they differ: ``for_replica``)."""
        return self._shared("attraction", self.attractions)

    @property
    def uniform_replicas(self) -> bool:
        """Whether every replica has the same friction and attraction."""
        return len(set(self.frictions)) == 1 and len(set(self.attractions)) == 1

    def for_replica(self, replica: int) -> "FlexibleScene":
        """This scene with every replica given replica ``replica``'s friction and attraction (the constants of its
        model, engine/flexible.FlexibleModel)."""
        if self.uniform_replicas:
            return self
        R = self.replicas
        return replace(self, frictions=(self.frictions[replica],) * R, attractions=(self.attractions[replica],) * R)

    @property
    def interaction(self) -> Interaction:
        """The normal-force parameters in the rigid model's form (f_att = A_N, the largest of the replicas' where they
        differ; cutoff = h_nor); the law is Eq. 4.4."""
        return Interaction(self.f_rep, self.a_rep, max(self.attractions), self.a_att, self.normal_cutoff)

    # ---- geometry ---------------------------------------------------------------------------------------------
    @property
    def segment_aspect_ratio(self) -> float:
        """r_ps = l/b = r_p / N_seg."""
        return self.aspect_ratio / self.segments

    @property
    def segment_half_length(self) -> float:
        return self.segment_aspect_ratio

    @property
    def n_segments(self) -> int:
        """Segments per replica, N_fib N_seg."""
        return self.n_fibers * self.segments

    # ---- constants -------------------------------------------------------------------------------------------
    @property
    def bending_constant(self) -> float:
        """k_b* of Eq. 2.64 (physics.flexible.bending_constant), T_s per radian."""
        return flexible_physics.bending_constant(self.stiffness, self.segments)

    @property
    def twisting_constant(self) -> float:
        """k_t* of Sec. 2.11 (physics.flexible.twisting_constant)."""
        return flexible_physics.twisting_constant(self.stiffness, self.segments)

    @property
    def elastic_dt_limit(self) -> float:
        """Largest stable dt* of the bending and twisting modes (physics.flexible.elastic_stability_limit)."""

        return flexible_physics.elastic_stability_limit(self.stiffness, self.segments, self.bend_angle, self.resistance)

    @property
    def contact_dt_limit(self) -> float:
        """Largest dt* that holds an attractive contact at h_eq (physics.flexible.contact_stability_limit; inf
        without attraction), the smallest over the replicas' A_N."""

        return min(flexible_physics.contact_stability_limit(self.f_rep, self.a_rep, a_n, self.a_att, self.resistance)
                   for a_n in set(self.attractions))

    @property
    def overlap_h_min(self) -> float:
        """The smallest h the normal force sees: overlap_cap - 2, or -inf without a cap (physics.flexible.normal_force_magnitude)."""
        return -math.inf if self.overlap_cap is None else self.overlap_cap - 2.0

    @property
    def pairs_interact(self) -> bool:
        """Whether segment pairs can exert forces: more than one fiber (or a fiber that can touch itself) and a
        repulsion or attraction in some replica (else the backends build no neighbour list)."""
        can_touch = self.n_fibers > 1 or self.segments > 2
        return can_touch and (self.f_rep > 0 or max(self.attractions) > 0)

    @property
    def contact_gap(self) -> float:
        """Centre-line distance below which two segments exert normal forces: 2 + h_nor."""
        return 2.0 + self.normal_cutoff

    # ---- the run-loop / writer interface shared with Scene -------------------------------------------------------
    @property
    def time_scale(self) -> str:
        return "shear"

    @property
    def peclet(self) -> tuple[float, ...]:
        """Non-Brownian: Pe = infinity for every replica."""
        return tuple(math.inf for _ in range(self.replicas))

    @property
    def shear_rates(self) -> tuple[float, ...]:
        """Dimensionless shear rate while sheared (the protocol may switch it off)."""
        return tuple(self.shear_rate for _ in range(self.replicas))

    @property
    def rotational_diffusivities(self) -> tuple[float, ...]:
        return tuple(0.0 for _ in range(self.replicas))

    def units(self) -> dict[str, str]:
        return {
            "length_unit": "b (fiber radius)",
            "time_unit": "t_s = 1/shear_rate",
            "force_unit": "F_s = 6 pi eta0 b l / t_s (l: segment half-length)",
            "torque_unit": "T_s = 8 pi eta0 l^3 / t_s (l: segment half-length)",
            "stress_unit": "eta0 / t_s",
        }


def parse_protocol(cfg: dict, dt: float, t_end: float):
    """The validated Protocol of ``cfg["protocol"]`` (defaults filled in, written back) for a run of ``dt``, ``t_end``."""
    from .engine.protocol import Protocol

    raw = cfg["protocol"]
    kind = raw.get("kind", "none")
    if not isinstance(kind, str) or kind not in PROTOCOL_KEYS:
        raise ConfigError("protocol.kind", f"must be 'none' or 'dry_rehydrate', got {kind!r}")
    unknown = set(raw) - PROTOCOL_KEYS[kind]
    if unknown:
        raise ConfigError(f"protocol.{first_unknown(unknown)}", f"unknown key for kind '{kind}'; allowed: {sorted(PROTOCOL_KEYS[kind])}")
    full = {**{k: v for k, v in PROTOCOL_DEFAULTS.items() if k in PROTOCOL_KEYS[kind]}, **raw, "kind": kind}
    cfg["protocol"] = full
    if kind == "none":
        rest = full.get("rest_from")
        if rest is not None:
            rest = number(full, "rest_from", low=0.0, path="protocol.rest_from")
        return Protocol(kind="none", rest_from=rest)
    times = full.get("t")
    if not isinstance(times, list) or len(times) != 6:
        raise ConfigError("protocol.t", f"must be a list of the six times [t1, t2, t3, t4, t5, t6] (Eq. 4.6), got {times!r}")
    t = tuple(number({"t": v}, "t", low=0.0, path="protocol.t") for v in times)
    if any(b < a for a, b in zip(t, t[1:])):
        raise ConfigError("protocol.t", f"must be non-decreasing, t1 <= t2 <= ... <= t6, got {list(t)}")
    alpha = number(full, "alpha", low=0.0, low_open=True, path="protocol.alpha")
    beta = number(full, "beta", low=0.0, low_open=True, path="protocol.beta")
    for name, value in (("alpha", alpha), ("beta", beta)):
        if value >= 1.0:
            raise ConfigError(f"protocol.{name}", f"must be in (0, 1), got {value}")
    ratio = number(full, "ratio", low=1.0, low_open=True, path="protocol.ratio")
    box_every = number(full, "box_every", low=0.0, low_open=True, path="protocol.box_every")
    k = int(round(box_every / dt))
    if k < 1 or abs(k * dt - box_every) > 1e-6 * box_every:
        raise ConfigError("protocol.box_every", f"must be a whole multiple of dt = {dt}, got {box_every}")
    need_dry, need_wet = Protocol.drying_time(alpha, ratio), Protocol.drying_time(beta, ratio)
    if t[1] - t[0] < need_dry * (1 - 1e-9):
        raise ConfigError("protocol.t", f"drying from t1 = {t[0]} to t2 = {t[1]} with alpha = {alpha} does not reach"
                                        f" Phi_max = {ratio} Phi_min; t2 - t1 must be at least {need_dry:.4f}")
    if t[3] - t[2] < need_wet * (1 - 1e-9):
        raise ConfigError("protocol.t", f"rehydrating from t3 = {t[2]} to t4 = {t[3]} with beta = {beta} does not return"
                                        f" to Phi_min; t4 - t3 must be at least {need_wet:.4f}")
    if t_end > t[5] * (1 + 1e-12):
        raise ConfigError("t_end", f"must not exceed the protocol's last time t6 = {t[5]}, got {t_end}")
    if not isinstance(full.get("allow_box_jumps", False), bool):  # no default written back: scene hashes stay as they were
        raise ConfigError("protocol.allow_box_jumps", f"must be true or false, got {full['allow_box_jumps']!r}")
    return Protocol(kind="dry_rehydrate", times=t, alpha=alpha, beta=beta, ratio=ratio, box_every=box_every)


def check_box_jumps(protocol, side: float, reach: float, h_min: float, allowed: bool) -> None:
    """Refuse a protocol whose box changes can push fibers into each other deeper than the overlap cap in one change
    (Protocol.largest_drying_jump, largest_box_jump): there the capped repulsion stops growing and the pair stays
    crossed, silently (docs/flexible.md, "Box changes"). Without a cap a jump this deep ends in a runaway overlap,
    which stops the run by itself, so only capped scenes are checked. ``side`` is the box side at Phi_min, ``reach``
    the largest distance of two touching fibers' centres.
    """
    depth = -h_min
    if allowed or not math.isfinite(depth):
        return
    every = protocol.box_every
    for key, rate, jump, length, what in (
        ("alpha", protocol.alpha, protocol.largest_drying_jump(reach), reach,
         f"a drying box change moves touching fibers' centres (up to {reach:.1f} b apart) together by up to"),
        ("beta", protocol.beta, protocol.largest_box_jump(side), side,
         f"a rehydration box change grows the side (up to {side:.1f} b) by up to"),
    ):
        if jump <= depth:
            continue
        rate_min = (1.0 - depth / length) ** (3.0 / (10.0 * every))
        every_max = 3.0 * math.log(1.0 - depth / length) / (10.0 * math.log(rate))
        raise ConfigError(f"protocol.{key}", f"{what} {jump:.3f} b at once, deeper than the overlap cap's {depth:.3f} b"
                                             f" (interaction.overlap_cap): the pairs it presses are pushed through each"
                                             f" other and stay crossed; need {key} >= {rate_min:.6f} at box_every = {every},"
                                             f" or box_every <= {every_max:.4g} at {key} = {rate}, or protocol.allow_box_jumps: true")


def build_flexible_scene(user: dict) -> FlexibleScene:
    """Validate a ``model: flexible`` scene (keys in docs/flexible.md). Raises ConfigError on the first bad key."""
    known = set(FLEXIBLE_DEFAULTS)
    unknown = set(user) - known
    if unknown:
        bad = first_unknown(unknown)
        hint = "; the flexible model is non-Brownian, use 'shear_rate'" if bad == "peclet" else ""
        raise ConfigError(bad, f"unknown key for model 'flexible'{hint}; allowed: {sorted(known)}")
    cfg = merge_config(FLEXIBLE_DEFAULTS, FLEXIBLE_KNOWN_SUB, user,
                       whole={"protocol": "{kind: none} or {kind: dry_rehydrate, t: [...]}"})

    segments = number(cfg, "segments", low=2, high=1000, integer=True)
    rp = number(cfg, "aspect_ratio", low=0.0, low_open=True, high=MAX_ASPECT_RATIO * segments)
    if rp / segments <= 1.5:
        raise ConfigError("aspect_ratio", f"must exceed 1.5 x segments = {1.5 * segments} so that each segment has"
                                          f" r_ps = r_p / segments > 1.5 (r_e = 0.7 r_ps > 1), got {rp}")
    bend = number(cfg, "bend_angle", low=0.0, high=math.pi / 2)
    twist = number(cfg, "twist_angle", low=-math.pi, high=math.pi)
    stiffness = number(cfg, "stiffness", low=0.0, low_open=True)
    n = number(cfg, "n_fibers", low=1, high=MAX_FIBERS, integer=True)
    replicas = number(cfg, "replicas", low=1, high=MAX_REPLICAS, integer=True)
    mu = per_replica_numbers(cfg, "friction", replicas, "friction coefficients", low=0.0)
    friction_iterations = number(cfg, "friction_iterations", low=1, high=1000, integer=True)
    a_n = per_replica_numbers(cfg, "attraction", replicas, "attraction strengths", low=0.0)
    cut = cfg["cutoffs"]
    h_nor = number(cut, "normal", low=0.0, low_open=True, high=20.0, path="cutoffs.normal")
    h_fric = number(cut, "friction", low=0.0, low_open=True, path="cutoffs.friction")
    if h_fric > h_nor:
        raise ConfigError("cutoffs.friction", f"must be in (0, cutoffs.normal = {h_nor}], got {h_fric}")
    it = cfg["interaction"]
    f_rep = number(it, "f_rep", low=0.0, path="interaction.f_rep")
    a_rep = number(it, "a_rep", low=0.0, low_open=True, path="interaction.a_rep")
    a_att = number(it, "a_att", low=0.0, path="interaction.a_att")
    cap = it["overlap_cap"]
    if cap is not None:
        cap = number(it, "overlap_cap", low=0.0, low_open=True, high=2.0, path="interaction.overlap_cap")
    shear = number(cfg, "shear_rate", low=0.0)
    if cfg["brownian"] is not False:
        raise ConfigError("brownian", f"the flexible model is non-Brownian: must be false, got {cfg['brownian']!r}")
    dt, t_end, frame_steps, series_steps, seed = run_length(cfg)
    skin = number(cfg["neighbour"], "skin", low=0.0, low_open=True, high=50.0, path="neighbour.skin")
    max_overlap = number(cfg, "max_overlap", low=0.0, low_open=True, high=2.0)
    if not isinstance(cfg["allow_small_box"], bool):
        raise ConfigError("allow_small_box", f"must be true or false, got {cfg['allow_small_box']!r}")
    if cfg["backend"] not in ("numpy", "cupy", "cpu", "auto"):
        raise ConfigError("backend", f"must be 'numpy', 'cupy' (backends/cupy_flexible_step.py), 'cpu' (backends/cpu_flexible.py)"
                                     f" or 'auto' (cpu where it builds), got {cfg['backend']!r}")
    if cfg["precision"] != "float64":
        raise ConfigError("precision", f"the flexible model runs in 'float64' only (both backends), got {cfg['precision']!r}")
    init = cfg["init"]
    if not isinstance(init, str) or not (init == "random" or init.endswith(".nc")):
        raise ConfigError("init", f"must be 'random' or a path to a flexible trajectory .nc file, got {init!r}")
    protocol = parse_protocol(cfg, dt, t_end)

    res = resistance_functions(rp / segments)
    dt_elastic = flexible_physics.elastic_stability_limit(stiffness, segments, bend, res)
    if dt > dt_elastic:
        raise ConfigError("dt", f"must be below {dt_elastic:.4g}, the stability limit of the explicit step for the"
                                f" bending and twisting modes (stiffness {stiffness}, {segments} segments of r_ps ="
                                f" {rp / segments:g}; physics.flexible.elastic_stability_limit), got {dt}; beyond it"
                                f" the fibers' deviations grow without a NaN, so the run would be wrong, not stopped")

    h_self, s_i, s_j = flexible_physics.self_overlap(bend, twist, segments, rp / segments)
    if h_self < 0.0:
        raise ConfigError("bend_angle", f"with twist_angle {twist} and {segments} segments the equilibrium shape overlaps"
                                        f" itself (segments {s_i} and {s_j}, h = {h_self:.3f} b); use a smaller bend_angle")

    v_fib = fiber_volume(rp)
    box = box_sides(cfg, user, n, v_fib)
    smallest = min(box) * protocol.box_scale(protocol.times[2]) if protocol.drying else min(box)
    L = 2.0 * rp
    if smallest < FLEXIBLE_MIN_BOX_FIBER_LENGTHS * L:
        msg = (f"the smallest box side during the run, {smallest:.3f} b, is below {FLEXIBLE_MIN_BOX_FIBER_LENGTHS} L ="
               f" {FLEXIBLE_MIN_BOX_FIBER_LENGTHS * L:.1f} b (Ch. 4); use more fibers or a smaller ratio")
        if not cfg["allow_small_box"]:
            raise ConfigError("box", msg + " or set allow_small_box: true")
        warnings.warn(msg + " (allowed by allow_small_box)", stacklevel=2)
    reach = image_reach(2.0 * rp / segments, h_nor, skin)
    if smallest <= 2.0 * reach:
        raise ConfigError("box", f"every side must exceed 2 (2 l + 2 + cutoffs.normal + skin) = {2 * reach:.3f} b at all"
                                 f" times so that each segment pair has one nearest image, got {smallest:.3f} b")
    check_box_jumps(protocol, max(box), 2.0 * rp + 2.0, -math.inf if cap is None else cap - 2.0, cfg["protocol"].get("allow_box_jumps", False))
    densest = n * v_fib / (box[0] * box[1] * box[2]) * (protocol.ratio if protocol.drying else 1.0)
    if densest > CYLINDER_CLOSE_PACKING:
        raise ConfigError("volume_fraction", f"exceeds close packing of spherocylinders ({CYLINDER_CLOSE_PACKING:.4f})"
                                             f" at Phi = {densest:.4f}")
    if not isinstance(cfg.get("title", ""), str):
        raise ConfigError("title", f"must be text, got {cfg['title']!r}")

    return FlexibleScene(
        config=cfg, aspect_ratio=rp, segments=segments, bend_angle=bend, twist_angle=twist, stiffness=stiffness,
        frictions=mu, friction_iterations=friction_iterations, attractions=a_n, friction_cutoff=h_fric, normal_cutoff=h_nor, f_rep=f_rep, a_rep=a_rep,
        a_att=a_att, overlap_cap=cap, protocol=protocol, n_fibers=n, box=box, shear_rate=shear, dt=dt, t_end=t_end,
        frame_every_steps=frame_steps, series_every_steps=series_steps, seed=seed, replicas=replicas, init=init,
        skin=skin, max_overlap=max_overlap, backend=cfg["backend"], precision="float64",
        resistance=res, replica_seeds=replica_seeds(cfg, replicas),
    )  # fmt: skip
