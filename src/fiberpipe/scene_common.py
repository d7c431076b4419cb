"""What the rigid and the flexible scene schemas share (scene.py, flexible_scene.py): the error type, number and
key checks, merging user keys into defaults, the geometry and run-length quantities, the box and the seeds."""
from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass
from typing import ClassVar

from . import config_yaml
from .physics.geometry import CYLINDER_CLOSE_PACKING

ROTATIONAL_TIME_SCALE_BELOW_PECLET = 1e-2
"""Eq. 2.60: below this Peclet number the time unit is 1/D_R."""
MAX_FIBERS = 2**30
"""Most fibers of one replica (2 per fiber atoms of a netCDF dimension; memory is checked before a run too)."""
MAX_REPLICAS = 4096
"""Most replicas of one run (one trajectory file each)."""
MAX_ASPECT_RATIO = 1e4
"""Largest r_p of a fiber (of a segment, linked fibers): the resistance functions (Eqs. 2.13-2.18, through
e = sqrt(1 - 1/r_e^2)) keep about eight digits there and none near 1e8, where 1 - e rounds to zero."""


class ConfigError(ValueError):
    """An invalid scene value. The message names the key and what is allowed."""

    def __init__(self, key: str, message: str):
        self.key = key
        self.source = None  # the scene file, set by load_scene
        super().__init__(f"config key '{key}': {message}")


def number(cfg: dict, key: str, *, low=None, high=None, low_open=False, integer=False, path=None) -> float:
    name = path or key
    value, wrong = config_yaml.as_number(cfg[key], integer)
    if wrong:
        what = {"number": "a number", "finite": "finite", "whole": "a whole number"}[wrong]
        raise ConfigError(name, f"must be {what}, got {cfg[key]!r}")
    rng = f"{'(' if low_open else '['}{low if low is not None else '-inf'}, {high if high is not None else 'inf'}]"
    if low is not None and (value < low or (low_open and value == low)):
        raise ConfigError(name, f"must be in {rng}, got {value!r}")
    if high is not None and value > high:
        raise ConfigError(name, f"must be in {rng}, got {value!r}")
    return int(value) if integer else float(value)


def first_unknown(keys) -> str:
    """The first of some unknown keys, as text (keys of any YAML type sort by their text)."""
    return str(sorted(keys, key=str)[0])


def check_keys(mapping: dict, where: str = "") -> None:
    """Every key of a scene mapping is text (YAML also allows numbers, null and lists as keys)."""
    for key in mapping:
        if not isinstance(key, str):
            raise ConfigError(f"{where}{key!r}", "keys must be text (a name such as 'n_fibers')")


def merge_config(defaults: dict, sections: dict, user: dict, whole: dict | None = None) -> dict:
    """``defaults`` (deep-copied) updated by ``user``: the keys of ``sections`` are sub-mappings whose known keys
    (``sections[key]``) are merged one by one; the keys of ``whole`` are mappings taken as given (``whole[key]``
    an example for the error message); any other key replaces its default."""
    out = copy.deepcopy(defaults)
    for key, value in user.items():
        if key in sections:
            if not isinstance(value, dict):
                raise ConfigError(key, f"must be a mapping with keys {sorted(sections[key])}, got {value!r}")
            check_keys(value, f"{key}.")
            unknown = set(value) - sections[key]
            if unknown:
                raise ConfigError(f"{key}.{first_unknown(unknown)}", f"unknown key; allowed: {sorted(sections[key])}")
            out[key].update(value)
        elif whole and key in whole:
            if not isinstance(value, dict):
                raise ConfigError(key, f"must be a mapping such as {whole[key]}, got {value!r}")
            check_keys(value, f"{key}.")
            out[key] = copy.deepcopy(value)
        else:
            out[key] = value
    return out


@dataclass(frozen=True)
class Interaction:
    """Normal-force law of Eq. 2.28 as configured: a_rep in 1/b, a_att in 1/b^2, cutoff h in b, and F in F_s
    (``units: thesis``) or in k_B T / b (``units: thermal``; Scene.force_unit_factors gives F_s per unit)."""

    f_rep: float
    a_rep: float
    f_att: float
    a_att: float
    cutoff: float
    units: str = "thesis"


def thermal_force_unit(aspect_ratio: float, Y_C: float, rotational_diffusivity: float) -> float:
    """k_B T / b in the force unit F_s = 6 pi eta0 b l / t_s (Eq. 2.59) of a scene whose isolated fiber has the
    dimensionless rotational diffusivity D_R* = D_R t_s (1 for t_s = 1/D_R, 1/Pe for t_s = 1/shear rate, Eq. 2.60).

    With k_B T = 8 pi eta0 l^3 Y^C D_R (Eq. 2.62): (k_B T / b) / F_s = (4/3) (l/b)^2 Y^C D_R t_s = (4/3) r_p^2 Y^C D_R*.
    """
    return 4.0 / 3.0 * aspect_ratio * aspect_ratio * Y_C * rotational_diffusivity


class SceneGeometry:
    """Fiber size, box and run-length quantities shared by the rigid and the flexible scene."""

    @property
    def half_length(self) -> float:
        """L/2 in b = r_p: the half-length l of a rigid fiber (r_p = l/b), of a whole linked fiber otherwise."""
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
        """Volume of one spherocylinder of the fiber's length in b^3: pi b^2 L + 4/3 pi b^3 (for a linked fiber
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

    PER_REPLICA_KEYS: ClassVar[tuple[str, ...]] = ()
    """Keys that may be a list of one value per replica (``peclet``; the linked fibers' ``friction``, ``attraction``)."""

    def replica_config(self, replica: int) -> dict:
        """The scene of one replica as a one-replica config (its own seed and its own value of every
        PER_REPLICA_KEYS list) when the replicas are a batch of independent runs (a list of seeds); otherwise the
        whole scene's config."""
        if not self.replica_seeds:
            return self.config
        cfg = {**self.config, "replicas": 1, "seed": int(self.replica_seeds[replica])}
        for key in self.PER_REPLICA_KEYS:
            if isinstance(self.config.get(key), list):
                cfg[key] = self.config[key][replica]
        return cfg


    def subset(self, replicas: list[int]):
        """This scene with only the replicas ``replicas`` (in that order), each keeping its seed and its values of the
        PER_REPLICA_KEYS lists: what a batch of independent runs (a list of seeds) goes on with when one of its
        replicas stopped (fiberpipe.simulation.run). ValueError for replicas that are streams of one seed, whose
        noise depends on their place in the run."""
        if not self.replica_seeds:
            raise ValueError("only a batch of independent runs (a list of seeds) can go on without some of its replicas")
        cfg = {**self.config, "replicas": len(replicas), "seed": [int(self.replica_seeds[i]) for i in replicas]}
        for key in self.PER_REPLICA_KEYS:
            if isinstance(self.config.get(key), list):
                cfg[key] = [self.config[key][i] for i in replicas]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the scene's warnings were given when it was built
            return self.rebuilt(cfg)

    def rebuilt(self, cfg: dict):
        """The scene of config ``cfg`` validated by this scene's own schema (each model's scene class defines it)."""
        raise NotImplementedError


@dataclass(frozen=True)
class SceneRun(SceneGeometry):
    """The fields every model's scene has (its own fields follow): the config it was built from, the fibers'
    r_p, count and box, the run length and output intervals, seeds, start, neighbour skin, overlap limit,
    backend and precision."""

    config: dict
    aspect_ratio: float
    n_fibers: int
    box: tuple[float, float, float]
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


def fiber_volume(aspect_ratio: float) -> float:
    return 2.0 * math.pi * aspect_ratio + 4.0 * math.pi / 3.0



def run_length(cfg: dict) -> tuple[float, float, int, int, int]:
    """(dt, t_end, frame interval in steps, series interval in steps, seed), validated."""
    dt = number(cfg, "dt", low=0.0, low_open=True, high=1.0)
    t_end = number(cfg, "t_end", low=0.0, low_open=True)
    if t_end < dt:
        raise ConfigError("t_end", f"must be at least one time step dt = {dt}, got {t_end}")
    out = cfg["output"]
    every = number(out, "every", low=0.0, low_open=True, path="output.every")
    frame_steps = int(round(every / dt))
    if frame_steps < 1 or abs(frame_steps * dt - every) > 1e-6 * every:
        raise ConfigError("output.every", f"must be a whole multiple of dt = {dt}, got {every}")
    series_steps = number(out, "series_every", low=1, integer=True, path="output.series_every")
    seed_cfg = {"seed": cfg["seed"][0] if isinstance(cfg["seed"], list) and cfg["seed"] else cfg["seed"]}
    seed = number(seed_cfg, "seed", low=0, high=2**32 - 1, integer=True)
    return dt, t_end, frame_steps, series_steps, seed


def per_replica_numbers(cfg: dict, key: str, replicas: int, what: str, **limits) -> tuple[float, ...]:
    """``cfg[key]`` as one validated number per replica: a number (every replica), or a list of ``replicas`` numbers
    (``what`` names them in the error, e.g. "Peclet numbers"); ``limits`` as for :func:`number`."""
    raw = cfg[key]
    values = raw if isinstance(raw, list) else [raw] * replicas
    if len(values) != replicas:
        raise ConfigError(key, f"a list of {what} needs one value per replica ({replicas}), got {len(values)}")
    return tuple(number({key: v}, key, **limits) for v in values)


def replica_seeds(cfg: dict, replicas: int) -> tuple[int, ...]:
    """``seed`` as a list: one seed per replica (a batch of independent runs, docs/scene.md), else ()."""
    raw = cfg["seed"]
    if not isinstance(raw, list):
        return ()
    if len(raw) != replicas:
        raise ConfigError("seed", f"a list of seeds needs one value per replica ({replicas}), got {len(raw)}")
    return tuple(number({"seed": v}, "seed", low=0, high=2**32 - 1, integer=True) for v in raw)


def box_sides(cfg: dict, user: dict, n: int, v_fib: float) -> tuple[float, float, float]:
    """Box sides from ``box`` or, for a cubic box, from ``volume_fraction`` (Eq. 2.121 with N_fib)."""
    if cfg["box"] is not None:
        box_raw = cfg["box"]
        if not isinstance(box_raw, list) or len(box_raw) != 3:
            raise ConfigError("box", f"must be a list [Lx, Ly, Lz] in units of b, got {box_raw!r}")
        if user.get("volume_fraction") is not None:
            raise ConfigError("volume_fraction", "give either 'volume_fraction' or 'box', not both")
        cfg["volume_fraction"] = None  # the config a trajectory stores (replica_config) then loads again as it is
        return tuple(number({"box": v}, "box", low=0.0, low_open=True) for v in box_raw)
    phi = number(cfg, "volume_fraction", low=0.0, low_open=True, high=CYLINDER_CLOSE_PACKING)
    side = (n * v_fib / phi) ** (1.0 / 3.0)
    return (side, side, side)
