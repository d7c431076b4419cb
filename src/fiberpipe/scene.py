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

import yaml

from .physics.resistance import ResistanceFunctions, resistance_functions

ROTATIONAL_TIME_SCALE_BELOW_PECLET = 1e-2
"""Eq. 2.60: below this Peclet number the time unit is 1/D_R."""


class ConfigError(ValueError):
    """An invalid scene value. The message names the key and what is allowed."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"config key '{key}': {message}")


DEFAULTS: dict[str, Any] = {
    "model": "rigid",
    "aspect_ratio": 10.0,
    "n_fibers": 1000,
    "volume_fraction": 0.05,
    "box": None,
    "peclet": 1.0,
    "brownian": True,
    "dt": 1.0e-5,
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
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(name, f"must be a number, got {value!r}")
    if integer and int(value) != value:
        raise ConfigError(name, f"must be a whole number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(name, f"must be finite, got {value!r}")
    rng = f"{'(' if low_open else '['}{low if low is not None else '-inf'}, {high if high is not None else 'inf'}]"
    if low is not None and (value < low or (low_open and value == low)):
        raise ConfigError(name, f"must be in {rng}, got {value!r}")
    if high is not None and value > high:
        raise ConfigError(name, f"must be in {rng}, got {value!r}")
    return int(value) if integer else float(value)


def _merge(defaults: dict, user: dict) -> dict:
    out = copy.deepcopy(defaults)
    for key, value in user.items():
        if key in KNOWN_SUB and isinstance(value, dict):
            unknown = set(value) - KNOWN_SUB[key]
            if unknown:
                raise ConfigError(f"{key}.{sorted(unknown)[0]}", f"unknown key; allowed: {sorted(KNOWN_SUB[key])}")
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


@dataclass(frozen=True)
class Scene:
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

    # ---- derived quantities -------------------------------------------------------------------------
    @property
    def half_length(self) -> float:
        """l / b = r_p."""
        return self.aspect_ratio

    @property
    def fiber_length(self) -> float:
        """L / b = 2 r_p."""
        return 2.0 * self.aspect_ratio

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
        """(I_perp*, I_par*) in 8 pi eta0 l^3 t_s from m* (Eqs. A.5, A.8):
        I_xx = m (4 l^2 + 3 b^2)/12 -> m* (4 r_p^2 + 3)/(16 r_p^2); I_zz = m b^2/2 -> 3 m*/(8 r_p^2)."""
        rp2 = self.aspect_ratio**2
        return self.mass * (4.0 * rp2 + 3.0) / (16.0 * rp2), 3.0 * self.mass / (8.0 * rp2)

    @property
    def volume(self) -> float:
        return self.box[0] * self.box[1] * self.box[2]

    @property
    def fiber_volume(self) -> float:
        """Volume of one spherocylinder in b^3: pi b^2 L + 4/3 pi b^3."""
        return fiber_volume(self.aspect_ratio)

    @property
    def volume_fraction(self) -> float:
        """Phi = N_fib v_fib / V (Eq. 2.121 with the missing N_fib restored)."""
        return self.n_fibers * self.fiber_volume / self.volume

    @property
    def number_density_nL3(self) -> float:
        """n L^3 (Eq. 2.122)."""
        return self.n_fibers * self.fiber_length**3 / self.volume

    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt))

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
    if isinstance(source, dict):
        user = copy.deepcopy(source)
    else:
        path = Path(source)
        if not path.exists():
            raise ConfigError("scene", f"file not found: {path}")
        try:
            user = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError("scene", f"not valid YAML: {exc}") from None
    if not isinstance(user, dict):
        raise ConfigError("scene", "must be a mapping of keys to values")
    return build_scene({**user, **(overrides or {})})


def build_scene(user: dict) -> Scene:
    unknown = set(user) - KNOWN_TOP
    if unknown:
        raise ConfigError(sorted(unknown)[0], f"unknown key; allowed: {sorted(KNOWN_TOP)}")
    cfg = _merge(DEFAULTS, user)

    if cfg["model"] != "rigid":
        if cfg["model"] == "flexible":
            raise ConfigError("model", "'flexible' (linked spherocylinders) is not implemented yet; allowed: 'rigid'")
        raise ConfigError("model", f"must be 'rigid', got {cfg['model']!r}")
    rp = _number(cfg, "aspect_ratio", low=1.0 / 0.7, low_open=True)
    if rp <= 1.5:
        raise ConfigError("aspect_ratio", f"must be > 1.5 so that r_e = 0.7 r_p > 1, got {rp}")
    n = _number(cfg, "n_fibers", low=1, integer=True)
    replicas = _number(cfg, "replicas", low=1, integer=True)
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
    seed = _number(cfg, "seed", low=0, high=2**32 - 1, integer=True)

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
    if cfg["backend"] not in ("numpy", "cupy"):
        raise ConfigError("backend", f"must be 'numpy' or 'cupy', got {cfg['backend']!r}")
    if cfg["precision"] not in ("float64", "float32"):
        raise ConfigError("precision", f"must be 'float64' or 'float32', got {cfg['precision']!r}")
    if cfg["backend"] == "numpy" and cfg["precision"] != "float64":
        raise ConfigError("precision", "the numpy reference backend runs in 'float64' only")
    init = cfg["init"]
    if not isinstance(init, str) or not init:
        raise ConfigError("init", f"must be 'random', 'lattice' or a path to a trajectory .nc file, got {init!r}")
    if init not in ("random", "lattice") and not init.endswith(".nc"):
        raise ConfigError("init", f"must be 'random', 'lattice' or a path to a trajectory .nc file, got {init!r}")

    v_fib = fiber_volume(rp)
    if cfg["box"] is not None:
        box_raw = cfg["box"]
        if not isinstance(box_raw, list) or len(box_raw) != 3:
            raise ConfigError("box", f"must be a list [Lx, Ly, Lz] in units of b, got {box_raw!r}")
        box = tuple(_number({"box": v}, "box", low=0.0, low_open=True) for v in box_raw)
        if "volume_fraction" in user:
            raise ConfigError("volume_fraction", "give either 'volume_fraction' or 'box', not both")
    else:
        phi = _number(cfg, "volume_fraction", low=0.0, low_open=True, high=0.9069)
        side = (n * v_fib / phi) ** (1.0 / 3.0)
        box = (side, side, side)

    L = 2.0 * rp
    if min(box) < 3.0 * L:
        msg = f"box sides {tuple(round(b, 3) for b in box)} b are below 3 L = {3 * L} b (Sec. 2.15.1); use more fibres"
        if not cfg["allow_small_box"]:
            raise ConfigError("box", msg + " or set allow_small_box: true")
        warnings.warn(msg + " (allowed by allow_small_box)", stacklevel=2)
    reach = L + 2.0 + interaction.cutoff + skin
    if min(box) <= 2.0 * reach:
        raise ConfigError(
            "box",
            f"every side must exceed 2 (L + 2 + cutoff + skin) = {2 * reach:.3f} b so that each pair has one nearest image,"
            f" got {tuple(round(b, 3) for b in box)}",
        )
    if n * v_fib / (box[0] * box[1] * box[2]) > 0.9069:
        raise ConfigError("volume_fraction", "exceeds close packing of spherocylinders (0.9069)")

    frame_steps = max(1, frame_steps)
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
    )
