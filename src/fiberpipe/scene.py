"""Scene: a validated, dimensionless description of one simulation, built from a YAML mapping.

All non-dimensionalisation lives here (thesis Sec. 2.12-2.13, Tab. 2.1):

* lengths in the fiber radius b; the half-length is l = r_p b, so r_p = L/D = l/b;
* time scale t_s = 1/D_R for Brownian scenes with Pe < 1e-2, else t_s = 1/shear-rate (Eq. 2.60). Hence the
  dimensionless shear rate is shear_rate* = Pe (t_s = 1/D_R) or 1 (t_s = 1/shear-rate), and the dimensionless
  rotational diffusivity of an isolated fiber is D_R* = D_R t_s = 1 or 1/Pe (0 without Brownian motion);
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
from .engine.integrator import INTEGRATORS, NOISE_SCHEMES
from .flexible_scene import FLEXIBLE_DEFAULTS, FlexibleScene, build_flexible_scene
from .physics.forces import CONTACT_CUTOFF
from .physics.geometry import CYLINDER_CLOSE_PACKING, image_reach
from .physics.langevin import moments_of_inertia
from .physics.resistance import ResistanceFunctions, resistance_functions
from .physics.stress import STRESS_FORMS
from .scene_common import (MAX_ASPECT_RATIO, MAX_FIBERS, MAX_REPLICAS, ROTATIONAL_TIME_SCALE_BELOW_PECLET, ConfigError,
                           Interaction, SceneRun, box_sides, check_keys, fiber_volume, first_unknown,
                           merge_config, number, per_replica_numbers, replica_seeds, run_length,
                           thermal_force_unit)

__all__ = ["DEFAULTS", "FLEXIBLE_DEFAULTS", "ROTATIONAL_TIME_SCALE_BELOW_PECLET", "SCHEMAS", "ConfigError",
           "FlexibleScene", "Interaction", "Scene", "build_scene", "fiber_volume", "load_scene", "thermal_force_unit"]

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
    "interaction": {"f_rep": 150.0, "a_rep": 20.0, "f_att": 0.0, "a_att": 35.0, "cutoff": CONTACT_CUTOFF, "units": "thesis"},
    "neighbour": {"skin": 2.0},
    "max_overlap": 0.6,
    "mass": 0.0,
    "allow_small_box": False,
    "backend": "numpy",
    "precision": "float64",
    "title": "",
    "stress": "thesis",
    "noise": "ab2",
    "integrator": "ab2",
}

KNOWN_TOP = set(DEFAULTS)
KNOWN_SUB = {
    "output": {"every", "series_every"},
    "interaction": {"f_rep", "a_rep", "f_att", "a_att", "cutoff", "units"},
    "neighbour": {"skin"},
}
INTERACTION_UNITS = ("thesis", "thermal")
"""``interaction.units``: f_rep, f_att in the scene's force unit F_s (the thesis's law as printed, Eq. 3.7) or in
k_B T / b, held fixed whatever the time unit (thermal_force_unit converts)."""


@dataclass(frozen=True)
class Scene(SceneRun):
    """A validated rigid-fiber scene with every derived dimensionless constant."""

    PER_REPLICA_KEYS = ("peclet",)

    def rebuilt(self, cfg: dict) -> "Scene":
        return build_rigid_scene(cfg)

    peclet: tuple[float, ...]
    brownian: bool
    interaction: Interaction
    mass: float
    resistance: ResistanceFunctions = field(repr=False)
    replica_seeds: tuple[int, ...] = ()  # a list of seeds: each replica an independent run (noise_key)
    stress: str = "thesis"  # physics.stress.STRESS_FORMS: the thesis's slender-body form or the spheroid's own
    noise: str = "ab2"  # engine.integrator.NOISE_SCHEMES: AB2 on the noise too (thesis) or Euler-Maruyama
    integrator: str = "ab2"  # engine.integrator.INTEGRATORS: AB2 on the contacts too (thesis) or the stiff-contact split

    model = "rigid"  # its Model: fiberpipe.models.MODELS["rigid"]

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
        """Centre-line distance g below which two fibers interact: 2 + h_cut."""
        return 2.0 + self.interaction.cutoff

    def force_unit_factors(self) -> tuple[float, ...]:
        """F_s per unit of the configured f_rep, f_att, per replica: 1 (``units: thesis``) or the replica's k_B T / b
        in F_s (``units: thermal``, thermal_force_unit; it changes with the replica's Pe and time regime)."""
        if self.interaction.units == "thesis":
            return tuple(1.0 for _ in self.peclet)
        rp, yc = self.aspect_ratio, self.resistance.Y_C
        return tuple(thermal_force_unit(rp, yc, d) for d in self.rotational_diffusivities)

    def normal_force_laws(self) -> tuple[tuple[float, float, float, float], ...]:
        """(f_rep, a_rep, f_att, a_att) of Eq. 2.28 per replica with the forces in F_s (kernels: prm f_rep, f_att
        times the replica's RP_FORCE_UNIT, the same product)."""
        it = self.interaction
        return tuple((it.f_rep * k, it.a_rep, it.f_att * k, it.a_att) for k in self.force_unit_factors())

    def units(self) -> dict[str, str]:
        """The mapping to physical units, written into every output file."""
        ts = "1/D_R (rotational diffusivity of an isolated fiber)" if self.time_scale == "rotational_diffusion" else "1/shear_rate"
        return {
            "length_unit": "b (fiber radius)",
            "time_unit": f"t_s = {ts}",
            "force_unit": "F_s = 6 pi eta0 b l / t_s",
            "torque_unit": "T_s = 8 pi eta0 l^3 / t_s",
            "stress_unit": "eta0 / t_s",
            "interaction_force_unit": "F_s" if self.interaction.units == "thesis" else "k_B T / b (interaction.units: thermal)",
        }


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


def _interaction_units(it: dict, brownian: bool) -> str:
    """``interaction.units``, validated: thermal units need k_B T, i.e. a Brownian scene."""
    units = it["units"]
    if not isinstance(units, str) or units not in INTERACTION_UNITS:
        raise ConfigError("interaction.units", f"must be one of {list(INTERACTION_UNITS)} (f_rep, f_att in the force unit"
                                               f" F_s as the thesis prints them, or in k_B T / b), got {units!r}")
    if units == "thermal" and brownian is not True:
        raise ConfigError("interaction.units", "'thermal' (f_rep, f_att in k_B T / b) needs brownian: true; a"
                                               " non-Brownian scene has no k_B T")
    return units


def build_scene(user: dict):
    """Validate a scene mapping with the schema of its ``model`` key (SCHEMAS; default 'rigid')."""
    if not isinstance(user, dict):
        raise ConfigError("scene", f"must be a mapping of keys to values, got {user!r:.60}")
    check_keys(user)
    model = user.get("model", "rigid")
    if not isinstance(model, str) or model not in SCHEMAS:
        raise ConfigError("model", f"must be one of {', '.join(repr(m) for m in SCHEMAS)}, got {model!r}")
    return SCHEMAS[model](user)


def build_rigid_scene(user: dict) -> Scene:
    """Validate a ``model: rigid`` scene (keys in docs/simulator.md). Raises ConfigError on the first bad key."""
    unknown = set(user) - KNOWN_TOP
    if unknown:
        raise ConfigError(first_unknown(unknown), f"unknown key; allowed: {sorted(KNOWN_TOP)}")
    cfg = merge_config(DEFAULTS, KNOWN_SUB, user)
    rp = number(cfg, "aspect_ratio", low=1.0 / 0.7, low_open=True, high=MAX_ASPECT_RATIO)
    if rp <= 1.5:
        raise ConfigError("aspect_ratio", f"must be > 1.5 so that r_e = 0.7 r_p > 1, got {rp}")
    n = number(cfg, "n_fibers", low=1, high=MAX_FIBERS, integer=True)
    replicas = number(cfg, "replicas", low=1, high=MAX_REPLICAS, integer=True)
    if not isinstance(cfg["brownian"], bool):
        raise ConfigError("brownian", f"must be true or false, got {cfg['brownian']!r}")

    peclet = per_replica_numbers(cfg, "peclet", replicas, "Peclet numbers", low=0.0)
    if cfg["brownian"] and len(peclet) > 1:
        low = [pe < ROTATIONAL_TIME_SCALE_BELOW_PECLET for pe in peclet]
        if any(low) and not all(low):
            raise ConfigError("peclet", "replicas of one run must share a time scale: all Pe < 1e-2 or all Pe >= 1e-2")

    dt, t_end, frame_steps, series_steps, seed = run_length(cfg)

    it = cfg["interaction"]
    interaction = Interaction(
        f_rep=number(it, "f_rep", low=0.0, path="interaction.f_rep"),
        a_rep=number(it, "a_rep", low=0.0, low_open=True, path="interaction.a_rep"),
        f_att=number(it, "f_att", low=0.0, path="interaction.f_att"),
        a_att=number(it, "a_att", low=0.0, path="interaction.a_att"),
        cutoff=number(it, "cutoff", low=0.0, low_open=True, high=20.0, path="interaction.cutoff"),
        units=_interaction_units(it, cfg["brownian"]),
    )
    skin = number(cfg["neighbour"], "skin", low=0.0, low_open=True, high=50.0, path="neighbour.skin")
    max_overlap = number(cfg, "max_overlap", low=0.0, low_open=True, high=2.0)
    mass = number(cfg, "mass", low=0.0, high=1e6)
    if mass > 0 and not cfg["brownian"]:
        raise ConfigError("mass", "the inertial model (mass > 0) is the Brownian model of appendix A; set brownian: true or mass: 0")
    if not isinstance(cfg["allow_small_box"], bool):
        raise ConfigError("allow_small_box", f"must be true or false, got {cfg['allow_small_box']!r}")
    if cfg["backend"] not in ("numpy", "cupy", "cpu", "auto"):
        raise ConfigError("backend", f"must be 'numpy', 'cupy', 'cpu' or 'auto', got {cfg['backend']!r}")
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
    noise = cfg["noise"] = _integrator_noise(cfg, user, mass)  # the resolved scheme, so that Scene.config rebuilds it
    init = cfg["init"]
    if not isinstance(init, str) or not (init in ("random", "lattice", "hexagonal") or init.endswith(".nc")):
        raise ConfigError("init", "must be 'random', 'lattice' (rectangular, the thesis's), 'hexagonal' or a path to a"
                                  f" trajectory .nc file, got {init!r}")

    v_fib = fiber_volume(rp)
    box = box_sides(cfg, user, n, v_fib)

    L = 2.0 * rp
    if min(box) < 3.0 * L:
        msg = f"box sides {tuple(round(b, 3) for b in box)} b are below 3 L = {3 * L} b (Sec. 2.15.1); use more fibers"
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
    if n * v_fib / (box[0] * box[1] * box[2]) > CYLINDER_CLOSE_PACKING:
        raise ConfigError("volume_fraction", f"exceeds close packing of spherocylinders ({CYLINDER_CLOSE_PACKING:.4f})")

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
        replica_seeds=replica_seeds(cfg, replicas),
        stress=cfg["stress"],
        noise=noise,
        integrator=cfg["integrator"],
    )


def _integrator_noise(cfg: dict, user: dict, mass: float) -> str:
    """Check the key ``integrator``; the noise scheme it runs with (``split`` takes ``euler``, the default there)."""
    if cfg["integrator"] not in INTEGRATORS:
        raise ConfigError("integrator", f"must be one of {list(INTEGRATORS)} (AB2 on the contact forces too, the thesis's, or"
                                        f" the stiff-contact split: each pair's exact relaxation under the repulsion, AB2 flow,"
                                        f" Euler-Maruyama noise), got {cfg['integrator']!r}")
    if cfg["integrator"] != "split":
        return cfg["noise"]
    if mass > 0:
        raise ConfigError("integrator", "'split' is an integrator of the inertialess model; the inertial model (mass > 0)"
                                        " has its own update: use integrator 'ab2' or mass 0")
    if "noise" in user and cfg["noise"] != "euler":
        raise ConfigError("noise", f"integrator 'split' takes the Euler-Maruyama Brownian increment: noise must be 'euler'"
                                   f" (or left out), got {cfg['noise']!r}")
    return "euler"


SCHEMAS = {"rigid": build_rigid_scene, "flexible": build_flexible_scene}
"""A scene's ``model`` key -> its schema (the models' registry, fiberpipe.models, holds the same functions)."""
