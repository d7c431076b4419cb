"""Scene: a validated, dimensionless description of one simulation, built from a YAML mapping.

All non-dimensionalisation lives here (thesis Sec. 2.12-2.13, Tab. 2.1):

* lengths in the fibre radius b; the half-length is l = r_p b, so r_p = L/D = l/b;
* time scale t_s = 1/D_R for Brownian scenes with Pe < 1e-2, else t_s = 1/shear-rate (Eq. 2.60). Hence the
  dimensionless shear rate is shear_rate* = Pe (t_s = 1/D_R) or 1 (t_s = 1/shear-rate), and the dimensionless
  rotational diffusivity of an isolated fibre is D_R* = D_R t_s = 1 or 1/Pe (0 without Brownian motion);
* force scale F_s = 6 pi eta0 b l / t_s and torque scale T_s = 8 pi eta0 l^3 / t_s (Eq. 2.59);
* Brownian amplitudes (Eqs. 2.74-2.75, with delta(t) ~ 1/dt, Eq. 2.73). Writing k_B T through
  D_R = k_B T / (8 pi eta0 l^3 Y^C) (Eq. 2.62) gives k_B T t_s / (8 pi eta0 l^3) = Y^C D_R*, hence
      F_Br* = sqrt(8 r_p^2 Y^C D_R* / (3 dt*)) (A*)^(1/2) . sigma_F,
      T_Br* = sqrt(2 Y^C D_R* / dt*) (C*)^(1/2) . sigma_T,
  which reduce to Eqs. 2.81-2.82 when D_R* = 1. Check: the perpendicular rotational step then has variance
  (1/Y^C)^2 (2 Y^C D_R*/dt) Y^C dt^2 = 2 D_R* dt, i.e. D_R* exactly;
* volume fraction Phi = N_fib (2 pi r_p + 4 pi / 3) / V* (cylinder plus two hemispherical caps, in b^3).
  Correction to the thesis: Eq. 2.121 omits the factor N_fib.
"""
from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import config_yaml
from .physics.geometry import image_reach
from .physics.langevin import moments_of_inertia
from .engine.integrator import NOISE_SCHEMES
from .physics.resistance import ResistanceFunctions, resistance_functions
from .physics.stress import STRESS_FORMS

ROTATIONAL_TIME_SCALE_BELOW_PECLET = 1e-2
"""Eq. 2.60: below this Peclet number the time unit is 1/D_R."""
MAX_FIBERS = 2**30
"""Most fibres of one replica (2 per fibre atoms of a netCDF dimension; memory is checked before a run too)."""
MAX_REPLICAS = 4096
"""Most replicas of one run (one trajectory file each)."""
MAX_ASPECT_RATIO = 1e4
"""Largest r_p of a fibre (of a segment, linked fibres): the resistance functions (Eqs. 2.13-2.18, through
e = sqrt(1 - 1/r_e^2)) keep about eight digits there and none near 1e8, where 1 - e rounds to zero."""


class ConfigError(ValueError):
    """An invalid scene value. The message names the key and what is allowed."""

    def __init__(self, key: str, message: str):
        self.key = key
        self.source = None  # the scene file, set by load_scene
        super().__init__(f"config key '{key}': {message}")


DEFAULTS: dict[str, Any] = {
    "model": "rigid",
    "aspect_ratio": 10.0,
    "n_fibers": 1000,
    "volume_fraction": 0.05,
    "box": None,
    "peclet": 1.0,
    "brownian": True,
    "dt": 1.0e-6,
    "t_end": 10.0,
    "output": {"every": 0.1, "series_every": 100},
    "seed": 1,
    "replicas": 1,
    "init": "random",
    "interaction": {"f_rep": 150.0, "a_rep": 20.0, "f_att": 0.0, "a_att": 35.0, "cutoff": 0.66},
    "neighbour": {"skin": 2.0},
    "max_overlap": 0.6,
    "mass": 0.0,
    "allow_small_box": False,
    "backend": "numpy",
    "precision": "float64",
    "title": "",
    "stress": "thesis",
    "noise": "ab2",
}

KNOWN_TOP = set(DEFAULTS)
KNOWN_SUB = {
    "output": {"every", "series_every"},
    "interaction": {"f_rep", "a_rep", "f_att", "a_att", "cutoff"},
    "neighbour": {"skin"},
}


def _number(cfg: dict, key: str, *, low=None, high=None, low_open=False, integer=False, path=None) -> float:
    name = path or key
    value = cfg[key]
    if isinstance(value, str):
        # PyYAML reads 1e-5 (no dot) as a string: accept any text that is plainly a number
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(name, f"must be a number, got {value!r}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an integer beyond the float range
        finite = False
    if not finite:
        raise ConfigError(name, f"must be finite, got {value!r}")
    if integer and int(value) != value:
        raise ConfigError(name, f"must be a whole number, got {value!r}")
    rng = f"{'(' if low_open else '['}{low if low is not None else '-inf'}, {high if high is not None else 'inf'}]"
    if low is not None and (value < low or (low_open and value == low)):
        raise ConfigError(name, f"must be in {rng}, got {value!r}")
    if high is not None and value > high:
        raise ConfigError(name, f"must be in {rng}, got {value!r}")
    return int(value) if integer else float(value)


def _first_unknown(keys) -> str:
    """The first of some unknown keys, as text (keys of any YAML type sort by their text)."""
    return str(sorted(keys, key=str)[0])


def _check_keys(mapping: dict, where: str = "") -> None:
    """Every key of a scene mapping is text (YAML also allows numbers, null and lists as keys)."""
    for key in mapping:
        if not isinstance(key, str):
            raise ConfigError(f"{where}{key!r}", "keys must be text (a name such as 'n_fibers')")


def _merge(defaults: dict, user: dict) -> dict:
    out = copy.deepcopy(defaults)
    for key, value in user.items():
        if key in KNOWN_SUB:
            if not isinstance(value, dict):
                raise ConfigError(key, f"must be a mapping with keys {sorted(KNOWN_SUB[key])}, got {value!r}")
            _check_keys(value, f"{key}.")
            unknown = set(value) - KNOWN_SUB[key]
            if unknown:
                raise ConfigError(f"{key}.{_first_unknown(unknown)}", f"unknown key; allowed: {sorted(KNOWN_SUB[key])}")
            out[key].update(value)
        else:
            out[key] = value
    return out


@dataclass(frozen=True)
class Interaction:
    """Normal-force law of Eq. 2.28 (dimensionless: F in F_s, a_rep in 1/b, a_att in 1/b^2, cutoff h in b)."""

    f_rep: float
    a_rep: float
    f_att: float
    a_att: float
    cutoff: float


class _SceneGeometry:
    """Fibre size, box and run-length quantities shared by the rigid and the flexible scene."""

    @property
    def half_length(self) -> float:
        """L/2 in b = r_p: the half-length l of a rigid fibre (r_p = l/b), of a whole linked fibre otherwise."""
        return self.aspect_ratio

    @property
    def fiber_length(self) -> float:
        """L / b = 2 r_p."""
        return 2.0 * self.aspect_ratio

    @property
    def volume(self) -> float:
        return self.box[0] * self.box[1] * self.box[2]

    @property
    def fiber_volume(self) -> float:
        """Volume of one spherocylinder of the fibre's length in b^3: pi b^2 L + 4/3 pi b^3 (for a linked fibre
        as for a straight rigid one of the same r_p: the joints' caps overlap)."""
        return fiber_volume(self.aspect_ratio)

    @property
    def volume_fraction(self) -> float:
        """Phi = N_fib v_fib / V (Eq. 2.121 with the missing N_fib restored; Phi_min of a dry-rehydrate run)."""
        return self.n_fibers * self.fiber_volume / self.volume

    @property
    def number_density_nL3(self) -> float:
        """n L^3 (Eq. 2.122)."""
        return self.n_fibers * self.fiber_length**3 / self.volume

    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt))

    # ---- replicas as independent runs ----------------------------------------------------------------
    def noise_key(self, replica: int) -> tuple[int, int]:
        """The (seed, stream) key of replica ``replica``'s random numbers (noise and initial state).

        With one ``seed`` the replicas are streams of it, (seed, r). With a list of seeds each replica is the
        run of its own seed, (seed_r, 0): exactly what a one-replica scene with that seed draws, so a replica
        of a batch equals the simulation run on its own, whatever else is in the batch.
        """
        if self.replica_seeds:
            return int(self.replica_seeds[replica]), 0
        return int(self.seed), int(replica)

    def replica_config(self, replica: int) -> dict:
        """The scene of one replica as a one-replica config (its own seed and Pe) when the replicas are a batch of
        independent runs (a list of seeds); otherwise the whole scene's config."""
        if not self.replica_seeds:
            return self.config
        cfg = {**self.config, "replicas": 1, "seed": int(self.replica_seeds[replica])}
        if isinstance(self.config.get("peclet"), list):
            cfg["peclet"] = self.config["peclet"][replica]
        return cfg


@dataclass(frozen=True)
class Scene(_SceneGeometry):
    """A validated rigid-fibre scene with every derived dimensionless constant."""

    config: dict
    aspect_ratio: float
    n_fibers: int
    box: tuple[float, float, float]
    peclet: tuple[float, ...]
    brownian: bool
    dt: float
    t_end: float
    frame_every_steps: int
    series_every_steps: int
    seed: int
    replicas: int
    init: str
    interaction: Interaction
    skin: float
    max_overlap: float
    mass: float
    backend: str
    precision: str
    resistance: ResistanceFunctions = field(repr=False)
    replica_seeds: tuple[int, ...] = ()  # a list of seeds: each replica an independent run (noise_key)
    stress: str = "thesis"  # physics.stress.STRESS_FORMS: the thesis's slender-body form or the spheroid's own
    noise: str = "ab2"  # engine.integrator.NOISE_SCHEMES: AB2 on the noise too (thesis) or Euler-Maruyama

    # ---- derived quantities -------------------------------------------------------------------------
    @property
    def hydrodynamic_volume_fraction(self) -> float:
        """N (4 pi/3) l^3 / r_e^2 / V: volume fraction of the equivalent spheroids (semi-axes l, l/r_e) that set the
        drag and the ``spheroid`` stress; compare with the spheroid literature at this Phi, not volume_fraction."""
        r_e = self.resistance.equivalent_aspect_ratio
        return self.n_fibers * (4.0 * math.pi / 3.0) * self.aspect_ratio**3 / r_e**2 / self.volume

    @property
    def time_scale(self) -> str:
        """'rotational_diffusion' (t_s = 1/D_R) or 'shear' (t_s = 1/shear-rate), Eq. 2.60."""
        if self.brownian and max(self.peclet) < ROTATIONAL_TIME_SCALE_BELOW_PECLET:
            return "rotational_diffusion"
        return "shear"

    @property
    def shear_rates(self) -> tuple[float, ...]:
        """Dimensionless shear rate per replica: Pe for t_s = 1/D_R, 1 (or 0 at rest) for t_s = 1/shear-rate."""
        if self.time_scale == "rotational_diffusion":
            return tuple(self.peclet)
        return tuple(1.0 if pe > 0 else 0.0 for pe in self.peclet)

    @property
    def rotational_diffusivities(self) -> tuple[float, ...]:
        """D_R* = D_R t_s per replica: 1, 1/Pe, or 0 without Brownian motion."""
        if not self.brownian:
            return tuple(0.0 for _ in self.peclet)
        if self.time_scale == "rotational_diffusion":
            return tuple(1.0 for _ in self.peclet)
        return tuple(1.0 / pe for pe in self.peclet)

    def force_noise_amplitudes(self) -> tuple[float, ...]:
        """sqrt(8 r_p^2 Y^C D_R* / (3 dt)) per replica (module docstring; Eq. 2.81 when D_R* = 1)."""
        rp, yc = self.aspect_ratio, self.resistance.Y_C
        return tuple(math.sqrt(8.0 * rp * rp * yc * d / (3.0 * self.dt)) for d in self.rotational_diffusivities)

    def torque_noise_amplitudes(self) -> tuple[float, ...]:
        """sqrt(2 Y^C D_R* / dt) per replica (Eq. 2.82 when D_R* = 1)."""
        yc = self.resistance.Y_C
        return tuple(math.sqrt(2.0 * yc * d / self.dt) for d in self.rotational_diffusivities)

    @property
    def moments_of_inertia(self) -> tuple[float, float]:
        """(I_perp*, I_par*) in 8 pi eta0 l^3 t_s from m* (Eqs. A.5, A.8; physics.langevin.moments_of_inertia)."""
        return moments_of_inertia(self.mass, self.aspect_ratio)

    @property
    def contact_gap(self) -> float:
        """Centre-line distance g below which two fibres interact: 2 + h_cut."""
        return 2.0 + self.interaction.cutoff

    def units(self) -> dict[str, str]:
        """The mapping to physical units, written into every output file."""
        ts = "1/D_R (rotational diffusivity of an isolated fibre)" if self.time_scale == "rotational_diffusion" else "1/shear_rate"
        return {
            "length_unit": "b (fibre radius)",
            "time_unit": f"t_s = {ts}",
            "force_unit": "F_s = 6 pi eta0 b l / t_s",
            "torque_unit": "T_s = 8 pi eta0 l^3 / t_s",
            "stress_unit": "eta0 / t_s",
        }


def fiber_volume(aspect_ratio: float) -> float:
    return 2.0 * math.pi * aspect_ratio + 4.0 * math.pi / 3.0


def load_scene(source: str | Path | dict, overrides: dict | None = None) -> Scene:
    """Read and validate a scene from a YAML path or a mapping (plus top-level ``overrides``).

    Raises ConfigError on the first bad key.
    """
    where = None if isinstance(source, dict) else str(source)
    try:
        if where is None:
            user = copy.deepcopy(source)
        else:
            try:
                user = config_yaml.read_file(source)
            except config_yaml.YamlInputError as exc:
                raise ConfigError("scene", str(exc)) from None
            if user is None or user == {}:
                raise ConfigError("scene", "the file is empty; a scene file must set its keys (an empty file is never"
                                           " run as the default scene)")  # fmt: skip
        if not isinstance(user, dict):
            raise ConfigError("scene", f"must be a mapping of keys to values, got {type(user).__name__} {user!r:.60}")
        return build_scene({**user, **(overrides or {})})
    except ConfigError as exc:
        exc.source = where
        raise


def _run_length(cfg: dict) -> tuple[float, float, int, int, int]:
    """(dt, t_end, frame interval in steps, series interval in steps, seed), validated."""
    dt = _number(cfg, "dt", low=0.0, low_open=True, high=1.0)
    t_end = _number(cfg, "t_end", low=0.0, low_open=True)
    if t_end < dt:
        raise ConfigError("t_end", f"must be at least one time step dt = {dt}, got {t_end}")
    out = cfg["output"]
    every = _number(out, "every", low=0.0, low_open=True, path="output.every")
    frame_steps = int(round(every / dt))
    if frame_steps < 1 or abs(frame_steps * dt - every) > 1e-6 * every:
        raise ConfigError("output.every", f"must be a whole multiple of dt = {dt}, got {every}")
    series_steps = _number(out, "series_every", low=1, integer=True, path="output.series_every")
    seed_cfg = {"seed": cfg["seed"][0] if isinstance(cfg["seed"], list) and cfg["seed"] else cfg["seed"]}
    seed = _number(seed_cfg, "seed", low=0, high=2**32 - 1, integer=True)
    return dt, t_end, frame_steps, series_steps, seed


def _replica_seeds(cfg: dict, replicas: int) -> tuple[int, ...]:
    """``seed`` as a list: one seed per replica (a batch of independent runs, docs/scene.md), else ()."""
    raw = cfg["seed"]
    if not isinstance(raw, list):
        return ()
    if len(raw) != replicas:
        raise ConfigError("seed", f"a list of seeds needs one value per replica ({replicas}), got {len(raw)}")
    return tuple(_number({"seed": v}, "seed", low=0, high=2**32 - 1, integer=True) for v in raw)


def _box(cfg: dict, user: dict, n: int, v_fib: float) -> tuple[float, float, float]:
    """Box sides from ``box`` or, for a cubic box, from ``volume_fraction`` (Eq. 2.121 with N_fib)."""
    if cfg["box"] is not None:
        box_raw = cfg["box"]
        if not isinstance(box_raw, list) or len(box_raw) != 3:
            raise ConfigError("box", f"must be a list [Lx, Ly, Lz] in units of b, got {box_raw!r}")
        if "volume_fraction" in user:
            raise ConfigError("volume_fraction", "give either 'volume_fraction' or 'box', not both")
        return tuple(_number({"box": v}, "box", low=0.0, low_open=True) for v in box_raw)
    phi = _number(cfg, "volume_fraction", low=0.0, low_open=True, high=0.9069)
    side = (n * v_fib / phi) ** (1.0 / 3.0)
    return (side, side, side)


def build_scene(user: dict) -> Scene:
    if not isinstance(user, dict):
        raise ConfigError("scene", f"must be a mapping of keys to values, got {user!r:.60}")
    _check_keys(user)
    if user.get("model") == "flexible":
        return build_flexible_scene(user)
    unknown = set(user) - KNOWN_TOP
    if unknown:
        raise ConfigError(_first_unknown(unknown), f"unknown key; allowed: {sorted(KNOWN_TOP)}")
    cfg = _merge(DEFAULTS, user)

    if cfg["model"] != "rigid":
        raise ConfigError("model", f"must be 'rigid' or 'flexible', got {cfg['model']!r}")
    rp = _number(cfg, "aspect_ratio", low=1.0 / 0.7, low_open=True, high=MAX_ASPECT_RATIO)
    if rp <= 1.5:
        raise ConfigError("aspect_ratio", f"must be > 1.5 so that r_e = 0.7 r_p > 1, got {rp}")
    n = _number(cfg, "n_fibers", low=1, high=MAX_FIBERS, integer=True)
    replicas = _number(cfg, "replicas", low=1, high=MAX_REPLICAS, integer=True)
    if not isinstance(cfg["brownian"], bool):
        raise ConfigError("brownian", f"must be true or false, got {cfg['brownian']!r}")

    pe_raw = cfg["peclet"]
    pe_list = pe_raw if isinstance(pe_raw, list) else [pe_raw] * replicas
    if len(pe_list) != replicas:
        raise ConfigError("peclet", f"a list of Peclet numbers needs one value per replica ({replicas}), got {len(pe_list)}")
    peclet = tuple(_number({"peclet": v}, "peclet", low=0.0) for v in pe_list)
    if cfg["brownian"] and len(peclet) > 1:
        low = [pe < ROTATIONAL_TIME_SCALE_BELOW_PECLET for pe in peclet]
        if any(low) and not all(low):
            raise ConfigError("peclet", "replicas of one run must share a time scale: all Pe < 1e-2 or all Pe >= 1e-2")

    dt, t_end, frame_steps, series_steps, seed = _run_length(cfg)

    it = cfg["interaction"]
    interaction = Interaction(
        f_rep=_number(it, "f_rep", low=0.0, path="interaction.f_rep"),
        a_rep=_number(it, "a_rep", low=0.0, low_open=True, path="interaction.a_rep"),
        f_att=_number(it, "f_att", low=0.0, path="interaction.f_att"),
        a_att=_number(it, "a_att", low=0.0, path="interaction.a_att"),
        cutoff=_number(it, "cutoff", low=0.0, low_open=True, high=20.0, path="interaction.cutoff"),
    )
    skin = _number(cfg["neighbour"], "skin", low=0.0, low_open=True, high=50.0, path="neighbour.skin")
    max_overlap = _number(cfg, "max_overlap", low=0.0, low_open=True, high=2.0)
    mass = _number(cfg, "mass", low=0.0, high=1e6)
    if mass > 0 and not cfg["brownian"]:
        raise ConfigError("mass", "the inertial model (mass > 0) is the Brownian model of appendix A; set brownian: true or mass: 0")
    if not isinstance(cfg["allow_small_box"], bool):
        raise ConfigError("allow_small_box", f"must be true or false, got {cfg['allow_small_box']!r}")
    if cfg["backend"] not in ("numpy", "cupy", "cpu", "auto"):
        raise ConfigError("backend", f"must be 'numpy', 'cupy', 'cpu' or 'auto', got {cfg['backend']!r}")
    if cfg["backend"] == "cpu" and mass > 0:
        raise ConfigError("backend", "the cpu backend has no inertial model (mass > 0); use 'numpy' or 'auto'")
    if cfg["precision"] not in ("float64", "float32"):
        raise ConfigError("precision", f"must be 'float64' or 'float32', got {cfg['precision']!r}")
    if cfg["backend"] in ("numpy", "auto") and cfg["precision"] != "float64":
        raise ConfigError("precision", f"the {cfg['backend']} backend runs in 'float64' only")
    if not isinstance(cfg["title"], str):
        raise ConfigError("title", f"must be text, got {cfg['title']!r}")
    if cfg["stress"] not in STRESS_FORMS:
        raise ConfigError("stress", f"must be one of {list(STRESS_FORMS)} (the thesis's slender-body stresslet or the"
                                    f" equivalent spheroid's full one), got {cfg['stress']!r}")
    if cfg["noise"] not in NOISE_SCHEMES:
        raise ConfigError("noise", f"must be one of {list(NOISE_SCHEMES)} (AB2 on the whole velocity, the thesis's, or"
                                   f" AB2 deterministic + Euler-Maruyama Brownian increment), got {cfg['noise']!r}")
    init = cfg["init"]
    if not isinstance(init, str) or not (init in ("random", "lattice", "hexagonal") or init.endswith(".nc")):
        raise ConfigError("init", "must be 'random', 'lattice' (rectangular, the thesis's), 'hexagonal' or a path to a"
                                  f" trajectory .nc file, got {init!r}")

    v_fib = fiber_volume(rp)
    box = _box(cfg, user, n, v_fib)

    L = 2.0 * rp
    if min(box) < 3.0 * L:
        msg = f"box sides {tuple(round(b, 3) for b in box)} b are below 3 L = {3 * L} b (Sec. 2.15.1); use more fibres"
        if not cfg["allow_small_box"]:
            raise ConfigError("box", msg + " or set allow_small_box: true")
        warnings.warn(msg + " (allowed by allow_small_box)", stacklevel=2)
    reach = image_reach(L, interaction.cutoff, skin)
    if min(box) <= 2.0 * reach:
        raise ConfigError(
            "box",
            f"every side must exceed 2 (L + 2 + cutoff + skin) = {2 * reach:.3f} b so that each pair has one nearest image,"
            f" got {tuple(round(b, 3) for b in box)}",
        )
    if n * v_fib / (box[0] * box[1] * box[2]) > 0.9069:
        raise ConfigError("volume_fraction", "exceeds close packing of spherocylinders (0.9069)")

    return Scene(
        config=cfg,
        aspect_ratio=rp,
        n_fibers=n,
        box=box,
        peclet=peclet,
        brownian=cfg["brownian"],
        dt=dt,
        t_end=t_end,
        frame_every_steps=frame_steps,
        series_every_steps=series_steps,
        seed=seed,
        replicas=replicas,
        init=init,
        interaction=interaction,
        skin=skin,
        max_overlap=max_overlap,
        mass=mass,
        backend=cfg["backend"],
        precision=cfg["precision"],
        resistance=resistance_functions(rp),
        replica_seeds=_replica_seeds(cfg, replicas),
        stress=cfg["stress"],
        noise=cfg["noise"],
    )


# ---- the flexible (linked-spherocylinder) model, thesis Secs. 2.3, 2.14-2.15 and Ch. 4 -----------------------------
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
    "cutoffs": {"friction": 0.33, "normal": 0.66},
    "interaction": {"f_rep": 150.0, "a_rep": 20.0, "a_att": 35.0},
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
    "interaction": {"f_rep", "a_rep", "a_att"},
    "cutoffs": {"friction", "normal"},
    "neighbour": {"skin"},
}
PROTOCOL_KEYS = {"none": {"kind", "rest_from"}, "dry_rehydrate": {"kind", "t", "alpha", "beta", "ratio", "box_every"}}
PROTOCOL_DEFAULTS = {"alpha": 0.9995, "beta": 0.9995, "ratio": 4.0, "box_every": 0.1, "rest_from": None}
FLEXIBLE_MIN_BOX_FIBRE_LENGTHS = 2.3
"""Ch. 4: box sides are at least 2.3 L, even at Phi_max."""


@dataclass(frozen=True)
class FlexibleScene(_SceneGeometry):
    """A validated linked-spherocylinder scene (non-Brownian, t_s = 1/shear rate) with its derived constants.

    ``aspect_ratio`` is the whole fibre's r_p = L/D; each of the ``segments`` segments has r_ps = r_p / segments
    (half-length l = r_ps b). Forces are in F_s = 6 pi eta0 b l / t_s and torques in T_s = 8 pi eta0 l^3 / t_s
    with the *segment* half-length l (Sec. 2.12). ``box`` is the initial box (Phi_min for dry-rehydrate runs).
    """

    config: dict
    aspect_ratio: float
    segments: int
    bend_angle: float
    twist_angle: float
    stiffness: float
    friction: float
    friction_iterations: int  # 1: Switzer's two-step approximation (Eqs. 2.92-2.93); more: fixed-point passes
    attraction: float
    friction_cutoff: float
    normal_cutoff: float
    f_rep: float
    a_rep: float
    a_att: float
    protocol: Any  # engine.protocol.Protocol
    n_fibers: int
    box: tuple[float, float, float]
    shear_rate: float
    dt: float
    t_end: float
    frame_every_steps: int
    series_every_steps: int
    seed: int
    replicas: int
    init: str
    skin: float
    max_overlap: float
    backend: str
    precision: str
    resistance: ResistanceFunctions = field(repr=False)  # of one segment (r_e = 0.7 r_ps)
    replica_seeds: tuple[int, ...] = ()  # a list of seeds: each replica an independent run (noise_key)

    model = "flexible"
    brownian = False
    mass = 0.0  # inertialess (read by code shared with the rigid model)

    @property
    def interaction(self) -> Interaction:
        """The normal-force parameters in the rigid model's form (f_att = A_N, cutoff = h_nor); the law is Eq. 4.4."""
        return Interaction(self.f_rep, self.a_rep, self.attraction, self.a_att, self.normal_cutoff)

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
        """k_b* = N_seg^4 S_eff / pi (Eq. 2.64), T_s per radian."""
        return self.segments**4 * self.stiffness / math.pi

    @property
    def twisting_constant(self) -> float:
        """k_t* = 0.67 k_b* (Sec. 2.11)."""
        return 0.67 * self.bending_constant

    @property
    def elastic_dt_limit(self) -> float:
        """Largest stable dt* of the bending and twisting modes (physics.flexible.elastic_stability_limit)."""
        from .physics.flexible import elastic_stability_limit

        return elastic_stability_limit(self.stiffness, self.segments, self.bend_angle, self.resistance)

    @property
    def contact_dt_limit(self) -> float:
        """Largest dt* that holds an attractive contact at h_eq (physics.flexible.contact_stability_limit; inf
        without attraction)."""
        from .physics.flexible import contact_stability_limit

        return contact_stability_limit(self.f_rep, self.a_rep, self.attraction, self.a_att, self.resistance)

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
            "length_unit": "b (fibre radius)",
            "time_unit": "t_s = 1/shear_rate",
            "force_unit": "F_s = 6 pi eta0 b l / t_s (l: segment half-length)",
            "torque_unit": "T_s = 8 pi eta0 l^3 / t_s (l: segment half-length)",
            "stress_unit": "eta0 / t_s",
        }


def _flexible_merge(user: dict) -> dict:
    out = copy.deepcopy(FLEXIBLE_DEFAULTS)
    for key, value in user.items():
        if key in FLEXIBLE_KNOWN_SUB:
            if not isinstance(value, dict):
                raise ConfigError(key, f"must be a mapping with keys {sorted(FLEXIBLE_KNOWN_SUB[key])}, got {value!r}")
            _check_keys(value, f"{key}.")
            unknown = set(value) - FLEXIBLE_KNOWN_SUB[key]
            if unknown:
                raise ConfigError(f"{key}.{_first_unknown(unknown)}", f"unknown key; allowed: {sorted(FLEXIBLE_KNOWN_SUB[key])}")
            out[key].update(value)
        elif key == "protocol":
            if not isinstance(value, dict):
                raise ConfigError("protocol", f"must be a mapping such as {{kind: none}} or {{kind: dry_rehydrate, t: [...]}}, got {value!r}")
            _check_keys(value, "protocol.")
            out[key] = copy.deepcopy(value)
        else:
            out[key] = value
    return out


def _protocol(cfg: dict, dt: float, t_end: float):
    from .engine.protocol import Protocol

    raw = cfg["protocol"]
    kind = raw.get("kind", "none")
    if not isinstance(kind, str) or kind not in PROTOCOL_KEYS:
        raise ConfigError("protocol.kind", f"must be 'none' or 'dry_rehydrate', got {kind!r}")
    unknown = set(raw) - PROTOCOL_KEYS[kind]
    if unknown:
        raise ConfigError(f"protocol.{_first_unknown(unknown)}", f"unknown key for kind '{kind}'; allowed: {sorted(PROTOCOL_KEYS[kind])}")
    full = {**{k: v for k, v in PROTOCOL_DEFAULTS.items() if k in PROTOCOL_KEYS[kind]}, **raw, "kind": kind}
    cfg["protocol"] = full
    if kind == "none":
        rest = full.get("rest_from")
        if rest is not None:
            rest = _number(full, "rest_from", low=0.0, path="protocol.rest_from")
        return Protocol(kind="none", rest_from=rest)
    times = full.get("t")
    if not isinstance(times, list) or len(times) != 6:
        raise ConfigError("protocol.t", f"must be a list of the six times [t1, t2, t3, t4, t5, t6] (Eq. 4.6), got {times!r}")
    t = tuple(_number({"t": v}, "t", low=0.0, path="protocol.t") for v in times)
    if any(b < a for a, b in zip(t, t[1:])):
        raise ConfigError("protocol.t", f"must be non-decreasing, t1 <= t2 <= ... <= t6, got {list(t)}")
    alpha = _number(full, "alpha", low=0.0, low_open=True, path="protocol.alpha")
    beta = _number(full, "beta", low=0.0, low_open=True, path="protocol.beta")
    for name, value in (("alpha", alpha), ("beta", beta)):
        if value >= 1.0:
            raise ConfigError(f"protocol.{name}", f"must be in (0, 1), got {value}")
    ratio = _number(full, "ratio", low=1.0, low_open=True, path="protocol.ratio")
    box_every = _number(full, "box_every", low=0.0, low_open=True, path="protocol.box_every")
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
    return Protocol(kind="dry_rehydrate", times=t, alpha=alpha, beta=beta, ratio=ratio, box_every=box_every)


def build_flexible_scene(user: dict) -> FlexibleScene:
    """Validate a ``model: flexible`` scene (keys in docs/flexible.md). Raises ConfigError on the first bad key."""
    known = set(FLEXIBLE_DEFAULTS)
    unknown = set(user) - known
    if unknown:
        bad = _first_unknown(unknown)
        hint = "; the flexible model is non-Brownian, use 'shear_rate'" if bad == "peclet" else ""
        raise ConfigError(bad, f"unknown key for model 'flexible'{hint}; allowed: {sorted(known)}")
    cfg = _flexible_merge(user)

    segments = _number(cfg, "segments", low=2, high=1000, integer=True)
    rp = _number(cfg, "aspect_ratio", low=0.0, low_open=True, high=MAX_ASPECT_RATIO * segments)
    if rp / segments <= 1.5:
        raise ConfigError("aspect_ratio", f"must exceed 1.5 x segments = {1.5 * segments} so that each segment has"
                                          f" r_ps = r_p / segments > 1.5 (r_e = 0.7 r_ps > 1), got {rp}")
    bend = _number(cfg, "bend_angle", low=0.0, high=math.pi / 2)
    twist = _number(cfg, "twist_angle", low=-math.pi, high=math.pi)
    stiffness = _number(cfg, "stiffness", low=0.0, low_open=True)
    mu = _number(cfg, "friction", low=0.0)
    friction_iterations = _number(cfg, "friction_iterations", low=1, high=1000, integer=True)
    a_n = _number(cfg, "attraction", low=0.0)
    cut = cfg["cutoffs"]
    h_nor = _number(cut, "normal", low=0.0, low_open=True, high=20.0, path="cutoffs.normal")
    h_fric = _number(cut, "friction", low=0.0, low_open=True, path="cutoffs.friction")
    if h_fric > h_nor:
        raise ConfigError("cutoffs.friction", f"must be in (0, cutoffs.normal = {h_nor}], got {h_fric}")
    it = cfg["interaction"]
    f_rep = _number(it, "f_rep", low=0.0, path="interaction.f_rep")
    a_rep = _number(it, "a_rep", low=0.0, low_open=True, path="interaction.a_rep")
    a_att = _number(it, "a_att", low=0.0, path="interaction.a_att")
    n = _number(cfg, "n_fibers", low=1, high=MAX_FIBERS, integer=True)
    replicas = _number(cfg, "replicas", low=1, high=MAX_REPLICAS, integer=True)
    shear = _number(cfg, "shear_rate", low=0.0)
    if cfg["brownian"] is not False:
        raise ConfigError("brownian", f"the flexible model is non-Brownian: must be false, got {cfg['brownian']!r}")
    dt, t_end, frame_steps, series_steps, seed = _run_length(cfg)
    skin = _number(cfg["neighbour"], "skin", low=0.0, low_open=True, high=50.0, path="neighbour.skin")
    max_overlap = _number(cfg, "max_overlap", low=0.0, low_open=True, high=2.0)
    if not isinstance(cfg["allow_small_box"], bool):
        raise ConfigError("allow_small_box", f"must be true or false, got {cfg['allow_small_box']!r}")
    if cfg["backend"] not in ("numpy", "cupy", "auto"):
        raise ConfigError("backend", f"must be 'numpy', 'cupy' (backends/cupy_flexible.py) or 'auto' (numpy: the cpu backend"
                                     f" has no linked fibres yet), got {cfg['backend']!r}")
    if cfg["precision"] != "float64":
        raise ConfigError("precision", f"the flexible model runs in 'float64' only (both backends), got {cfg['precision']!r}")
    init = cfg["init"]
    if not isinstance(init, str) or not (init == "random" or init.endswith(".nc")):
        raise ConfigError("init", f"must be 'random' or a path to a flexible trajectory .nc file, got {init!r}")
    protocol = _protocol(cfg, dt, t_end)
    from .physics.flexible import elastic_stability_limit, self_overlap

    res = resistance_functions(rp / segments)
    dt_elastic = elastic_stability_limit(stiffness, segments, bend, res)
    if dt > dt_elastic:
        raise ConfigError("dt", f"must be below {dt_elastic:.4g}, the stability limit of the explicit step for the"
                                f" bending and twisting modes (stiffness {stiffness}, {segments} segments of r_ps ="
                                f" {rp / segments:g}; physics.flexible.elastic_stability_limit), got {dt}; beyond it"
                                f" the fibres' deviations grow without a NaN, so the run would be wrong, not stopped")

    h_self, s_i, s_j = self_overlap(bend, twist, segments, rp / segments)
    if h_self < 0.0:
        raise ConfigError("bend_angle", f"with twist_angle {twist} and {segments} segments the equilibrium shape overlaps"
                                        f" itself (segments {s_i} and {s_j}, h = {h_self:.3f} b); use a smaller bend_angle")

    v_fib = fiber_volume(rp)
    box = _box(cfg, user, n, v_fib)
    smallest = min(box) * protocol.box_scale(protocol.times[2]) if protocol.drying else min(box)
    L = 2.0 * rp
    if smallest < FLEXIBLE_MIN_BOX_FIBRE_LENGTHS * L:
        msg = (f"the smallest box side during the run, {smallest:.3f} b, is below {FLEXIBLE_MIN_BOX_FIBRE_LENGTHS} L ="
               f" {FLEXIBLE_MIN_BOX_FIBRE_LENGTHS * L:.1f} b (Ch. 4); use more fibres or a smaller ratio")
        if not cfg["allow_small_box"]:
            raise ConfigError("box", msg + " or set allow_small_box: true")
        warnings.warn(msg + " (allowed by allow_small_box)", stacklevel=2)
    reach = image_reach(2.0 * rp / segments, h_nor, skin)
    if smallest <= 2.0 * reach:
        raise ConfigError("box", f"every side must exceed 2 (2 l + 2 + cutoffs.normal + skin) = {2 * reach:.3f} b at all"
                                 f" times so that each segment pair has one nearest image, got {smallest:.3f} b")
    densest = n * v_fib / (box[0] * box[1] * box[2]) * (protocol.ratio if protocol.drying else 1.0)
    if densest > 0.9069:
        raise ConfigError("volume_fraction", f"exceeds close packing of spherocylinders (0.9069) at Phi = {densest:.4f}")
    if not isinstance(cfg.get("title", ""), str):
        raise ConfigError("title", f"must be text, got {cfg['title']!r}")

    return FlexibleScene(
        config=cfg, aspect_ratio=rp, segments=segments, bend_angle=bend, twist_angle=twist, stiffness=stiffness,
        friction=mu, friction_iterations=friction_iterations, attraction=a_n, friction_cutoff=h_fric, normal_cutoff=h_nor, f_rep=f_rep, a_rep=a_rep,
        a_att=a_att, protocol=protocol, n_fibers=n, box=box, shear_rate=shear, dt=dt, t_end=t_end,
        frame_every_steps=frame_steps, series_every_steps=series_steps, seed=seed, replicas=replicas, init=init,
        skin=skin, max_overlap=max_overlap, backend=cfg["backend"], precision="float64",
        resistance=res, replica_seeds=_replica_seeds(cfg, replicas),
    )  # fmt: skip
