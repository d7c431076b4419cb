"""What a simulation costs before it runs: a calibration table of measured step times per backend, card and model.

A step of a system of N fibers (all replicas of one launch together, N = R x n) takes about

    t_step = fixed + N / rate

where ``fixed`` is the latency floor (launches and host checks on a GPU, Python and array overhead on the CPU)
and ``rate`` the fiber-steps per second the hardware reaches on large systems. Both are read off the benchmark
tables of docs/benchmarks.md (each entry names its source row); a dense start (the phi = 0.5 lattice rows)
has its own rate, and volume fractions in between are interpolated linearly; a rigid step is multiplied by the
``STEP_FACTORS`` that apply to its scene, and a linked-fiber step gets the surcharge of its flocs' friction solve
(``FLOCCULATION``) added per segment. The estimate is a planning figure, good to a factor of about two:
tests/test_batches.py and tests/test_cost_flocculation.py hold it against short measured runs on the CPU.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .flexible_scene import FLEXIBLE_DEFAULTS, parse_protocol
from .scene_common import per_replica_numbers


@dataclass(frozen=True)
class StepCost:
    """Step time t = fixed_s + N / rate of one (backend, card, model, precision, batched) combination."""

    fixed_s: float
    rate_dilute: float  # fiber-steps/s of large systems at phi 0.05
    rate_dense: float  # ... at phi 0.5
    source: str

    def seconds_per_step(self, n_total: int, volume_fraction: float) -> float:
        w = min(1.0, max(0.0, (volume_fraction - 0.05) / 0.45))
        rate = (1.0 - w) * self.rate_dilute + w * self.rate_dense
        return self.fixed_s + n_total / rate


CALIBRATION: dict[tuple[str, str, str, str, bool], StepCost] = {
    # (backend, card, model, precision, batched)
    ("cupy", "H100", "rigid", "float32", False): StepCost(
        20e-6, 2.8e9, 1.3e9, "docs/benchmarks.md, GPU backend run B (2026-12-12): 20 us at N 1600, 2.84e9 at 1.6e6, 1.32e9 dense"),
    ("cupy", "H100", "rigid", "float64", False): StepCost(
        26e-6, 1.45e9, 5.5e8, "docs/benchmarks.md, GPU backend run B: 26 us at N 1600, 1.45e9 at 4.1e5, 4.6e8-5.8e8 dense"),
    ("cupy", "H100", "rigid", "float32", True): StepCost(
        20e-6, 1.0e9, 4.6e8, "docs/benchmarks.md, 64 x 3200 batch at 224 us (9.1e8); dense scaled like the single system"),
    ("cupy", "H100", "rigid", "float64", True): StepCost(
        26e-6, 5.7e8, 2.2e8, "derived: the float32 batch rate x the float64/float32 ratio of the single system (0.57)"),
    ("cupy", "H100", "flexible", "float64", False): StepCost(
        7.0e-3, 1.28e7, 1.28e7, "docs/benchmarks.md, flexible on cupy (2026-12-15): 7.5-8.8 ms a step at 1280 x 5 segments, host-bound"),
    ("numpy", "CPU-2core", "rigid", "float64", False): StepCost(
        1.1e-3, 6.9e5, 4.0e5, "docs/benchmarks.md, numpy backend (2026-12-12): 1.49 ms at N 250, 23.3 ms at 16000"),
    ("numpy", "CPU-2core", "rigid", "float64", True): StepCost(
        1.1e-3, 6.9e5, 4.0e5, "the NumPy backend loops over replicas: a batch costs its members' sum"),
    ("cpu", "CPU-2core", "rigid", "float64", False): StepCost(
        6.7e-6, 2.4e6, 5.6e5, "docs/benchmarks.md, 'Cost model against the default's runs' (2026-12-18, 130bd45): a"
        " least-squares fit (in log step time) to the 236 rigid runs of the default workflow, one thread a job and two"
        " jobs on the 2 cores, as the workflow runs them; with STEP_FACTORS['cpu'], each run within 0.52-1.95x"),
    ("cpu", "CPU-2core", "flexible", "float64", False): StepCost(
        5.7e-5, 3.3e6, 3.3e6, "docs/benchmarks.md, 'Cost model against the default's runs' (2026-12-18): one thread"
        " a job, as the workflow runs it; 1.62 ms a step at 1280 x 5 segments, Phi 0.003, on one free core (4.1e6"
        " segment-steps/s past the fixed cost), x 0.8 for the denser Phi 0.012 of a drying run; the fixed cost from the"
        " default's 32 chapter-4 runs (48 x 4 segments: median 117 us a step, two jobs on the 2 cores)"),
    ("numpy", "CPU-2core", "flexible", "float64", False): StepCost(
        6.0e-3, 6.0e5, 6.0e5, "docs/benchmarks.md, flexible on numpy: 16.8-20.2 ms a step at 1280 x 5 segments"),
}
"""Measured step costs. Cards not listed are refused by ``step_cost`` with the list of those that are."""


@dataclass(frozen=True)
class Flocculation:
    """What a flocculated step costs over a dilute one, per segment, for one linked-fiber geometry on one backend.

    The dear part of a flocculated step is the static-friction solve of the contact groups: at mu = 0 a run that
    holds 0.44 contacts a segment (A_N = 50) steps within 16 % of a dilute one, at mu = 15 the held contacts and the
    groups they form make a step 2.4x (320 fibers) to 3.1x (1280) dearer (docs/benchmarks.md, "What a
    flocculating chapter-4 run costs"). Along a sheared run from a random start the surcharge grows as

        s(t) = s_sat(Phi, A_N) (1 - exp(-c(t) / ramp_strain)),   c(t) = integral of (Phi / Phi_ref) dgamma,

    c the strain weighted by the volume fraction (collisions come at a rate ~ Phi gamma-dot: the held contacts at
    Phi 0.012 saturated about 4x sooner than at 0.003), frozen at rest. ``s_sat`` is bilinear in (Phi, A_N)
    between the measured corners and clamped outside them. Any mu > 0 counts as the measured mu = 15 (mu = 5 at
    A_N = 20 held 0.21 contacts a segment where the mu = 15 interpolation says 0.24: on the high side); mu = 0
    costs nothing more.
    """

    backend: str
    geometry: tuple  # flocculation_geometry(scene) of the measured scene
    fibers: int  # the system size measured (the surcharge per segment grows with the groups, so with N)
    volume_fractions: tuple[float, float]  # Phi_ref = the first
    attractions: tuple[float, float]
    saturated_s: tuple[tuple[float, float], tuple[float, float]]  # [phi][A_N]: seconds a segment-step at saturation
    ramp_strain: float
    source: str

    def saturated_at(self, volume_fraction: float, attraction: float) -> float:
        def weight(x, lo_hi):
            lo, hi = lo_hi
            return min(1.0, max(0.0, (x - lo) / (hi - lo)))
        u, v = weight(volume_fraction, self.volume_fractions), weight(attraction, self.attractions)
        (a, b), (c, d) = self.saturated_s
        return (1 - u) * ((1 - v) * a + v * b) + u * ((1 - v) * c + v * d)


FLOCCULATION = (
    Flocculation(
        backend="cpu", geometry=(75.0, 5, 0.33, 0.66, 35.0), fibers=1280, volume_fractions=(0.003, 0.012),
        attractions=(0.0, 50.0), saturated_s=((0.17e-6, 0.55e-6), (1.2e-6, 1.5e-6)), ramp_strain=6.0,
        source="docs/benchmarks.md, 'What a flocculating chapter-4 run costs' (2026-12-18, 860762d): 1280 x 5"
        " segments, mu 15, capped, one thread; 200 steps timed every 1-2 strain units from a random start: 2.65 / 4.6-5.0"
        " ms a step at Phi 0.003 (A_N 0 / 50, strain 8-15; dilute 1.5-1.7 ms), 9.2 / 11.0 ms at Phi 0.012 (strain 3-4),"
        " each divided by the ramp's reach there; the ramp between the held contacts' (4.5) and the step time's (6-9)"),
)
"""Measured flocculation surcharges (the thesis's chapter-4 scene on the CPU engine). A linked-fiber scene of a
geometry or backend not listed is estimated without one: the cpu row's fixed cost, fitted to the default's small
chapter-4 runs, covers theirs; on cupy it is not measured."""


def flocculation_geometry(scene: dict) -> tuple:
    """The scene keys that set how a linked-fiber suspension flocculates, besides Phi, mu and A_N."""
    merged = {key: scene.get(key, FLEXIBLE_DEFAULTS[key]) for key in ("aspect_ratio", "segments", "cutoffs", "interaction")}
    cut = {**FLEXIBLE_DEFAULTS["cutoffs"], **merged["cutoffs"]}
    a_att = {**FLEXIBLE_DEFAULTS["interaction"], **merged["interaction"]}["a_att"]
    return (float(merged["aspect_ratio"]), int(merged["segments"]), float(cut["friction"]), float(cut["normal"]), float(a_att))


def flocculation_seconds(scene: dict, backend: str, samples: int = 1000) -> float:
    """The run-averaged flocculation surcharge, in seconds a segment-step, of a linked-fiber workflow scene on
    ``backend`` (Flocculation; 0 where none is measured). A batch's lists of friction and attraction are averaged
    over its replicas."""
    table = next((t for t in FLOCCULATION if t.backend == backend and t.geometry == flocculation_geometry(scene)), None)
    if table is None:
        return 0.0
    replicas = max(len(v) if isinstance(v, list) else 1 for v in (scene.get("friction", 0.0), scene.get("attraction", 0.0)))
    pairs = zip(*(per_replica_numbers({key: scene.get(key, 0.0)}, key, replicas, key) for key in ("friction", "attraction")))
    t_end, rate, phi_min = float(scene["t_end"]), float(scene.get("shear_rate", 1.0)), float(scene["volume_fraction"])
    protocol = parse_protocol({"protocol": dict(scene.get("protocol", {"kind": "none"}))}, float(scene["dt"]), t_end)
    t = (np.arange(samples) + 0.5) * (t_end / samples)
    phi = phi_min * np.array([protocol.phi_ratio(x) for x in t])
    sheared = np.array([protocol.sheared(x) for x in t], dtype=float)
    increment = sheared * rate * (t_end / samples) * phi / table.volume_fractions[0]
    collisions = np.cumsum(increment) - increment / 2  # at each sample's midpoint
    ramp = 1.0 - np.exp(-collisions / table.ramp_strain)
    total = sum(float(np.mean(np.array([table.saturated_at(f, a_n) for f in phi]) * ramp)) for mu, a_n in pairs if mu > 0.0)
    return total / replicas


CARD_OF_BACKEND = {"cupy": "H100", "numpy": "CPU-2core", "cpu": "CPU-2core"}
"""The card an estimate assumes for each backend unless one is named."""

SPLIT_STEP_FACTOR = 1.27
"""A step of ``integrator: split`` over an AB2 step: 1.25x (scene (b)) and 1.29x (the phi 0.6 solid) on the compiled
CPU engine (docs/benchmarks.md, "Split integrator, cost of a step"). Not measured on a card (the split adds one launch,
k_stiff_share, to the three-launch step): the same factor is assumed there."""

STEP_FACTORS: dict[str, dict[str, float]] = {
    "cpu": {"split": 1.37, "brownian": 1.29, "inertial": 1.77},
    "numpy": {"split": SPLIT_STEP_FACTOR},
    "cupy": {"split": SPLIT_STEP_FACTOR},
}
"""Step-time factors over a sheared AB2 step of the same N and phi, per backend: ``split`` (integrator: split),
``brownian`` (Pe < 1: the Brownian displacement rebuilds the neighbour list 5-30x more often than at Pe >= 10, measured
0.026-0.066 rebuilds a step against 0.001-0.006) and ``inertial`` (scene ``mass`` > 0). The cpu factors are fitted with
its calibration row to the default's 236 rigid runs (the split factor, 1.37, is near the 1.27 measured per step);
on numpy and cupy only the split's per-step factor is known, so the others are 1 there (not measured)."""

DEVICE_BYTES: dict[tuple[str, str], int] = {("rigid", "float32"): 1024, ("rigid", "float64"): 1536,
                                            ("flexible", "float64"): 16384}
"""Device memory per fiber (linked fibers: per segment) and replica of the GPU backends, (model, precision): about
twice the allocations counted on their host emulation (2026-12-18): rigid 472 / 696 B (float32 / float64) at the
starting 32 neighbour slots a fiber, at phi 0.05 and on the 0.5 lattice alike (3200 fibers, 2 replicas, after 5
steps: the arrays of CupyBackend and its snapshot); the linked-fiber device step 7.3 kB a segment at its starting
capacities (listed pairs 8 a segment, friction blocks 32; recounted by tests/test_batches.py). The factor two
covers the neighbour rows and scratch that a run grows on overflow."""
DEVICE_RESERVE_BYTES = 2 * 2**30
"""Device memory a job needs besides its arrays: the CUDA context, the compiled modules, cupy's memory pool."""
CARD_MEMORY_BYTES = {"H100": 78 * 2**30, "H200": 139 * 2**30}
"""The memory a job may use on each card (an H100 80GB shows about 78 GiB free, an H200 about 139 GiB)."""


def device_memory_bytes(scene: dict, replicas: int = 1) -> int:
    """Estimated device memory of one ``fiberpipe simulate`` of a workflow scene mapping with ``replicas`` systems
    of its size on ``backend: cupy`` (0 on the CPU backends)."""
    if scene.get("backend", "numpy") != "cupy":
        return 0
    model = scene.get("model", "rigid")
    per_row = DEVICE_BYTES[(model, scene.get("precision", "float64") if model == "rigid" else "float64")]
    return DEVICE_RESERVE_BYTES + replicas * _rows(scene) * per_row


def _rows(scene: dict) -> int:
    """The rows a backend steps per replica: fibers, or the segments of linked fibers."""
    return int(scene["n_fibers"]) * (int(scene.get("segments", 1)) if scene.get("model", "rigid") == "flexible" else 1)


RUNTIME_MARGIN = 2.0
"""SLURM runtime requests ask for RUNTIME_MARGIN x the estimate (plus the rule's minimum)."""


def runtime_request_minutes(estimate_s: float, attempt: int, min_runtime: int, max_runtime: int | None = None) -> int:
    """Minutes of wall time a simulate job asks for: min_runtime + RUNTIME_MARGIN x the estimate, times the
    attempt (a retry asks for more), at most ``max_runtime`` (a partition's limit: a longer job is killed there,
    keeps its checkpoint and goes on with ``--resume`` in its next attempt; :func:`attempts_needed`)."""
    want = int(_wanted_minutes(estimate_s, min_runtime)) * attempt
    return want if max_runtime is None else min(want, int(max_runtime))


def _wanted_minutes(estimate_s: float, min_runtime: int) -> float:
    return min_runtime + RUNTIME_MARGIN * estimate_s / 60.0


def attempts_needed(estimate_s: float, min_runtime: int, max_runtime: int | None = None) -> int:
    """Attempts of at most ``max_runtime`` minutes each that a job of ``estimate_s`` seconds needs, with the margin
    (1 without a limit)."""
    if max_runtime is None:
        return 1
    return max(1, math.ceil(_wanted_minutes(estimate_s, min_runtime) / max_runtime))


def step_cost(backend: str, model: str, precision: str, batched: bool, card: str | None = None) -> StepCost:
    if backend == "auto":  # Model.resolve where the engines build (fiberpipe.models)
        backend = "cpu"
    card = card or CARD_OF_BACKEND.get(backend, "")
    # the cpu engine advances a batch in one call (a thread a replica): like one system of all their fibers
    key = (backend, card, model, precision if backend == "cupy" else "float64", batched and backend == "cupy")
    if backend == "numpy" and batched:
        key = (backend, card, model, "float64", False)
    if key not in CALIBRATION:
        known = sorted({k[:4] for k in CALIBRATION})
        raise KeyError(f"no measured step cost for {key[:4]}; calibrated: {known}")
    return CALIBRATION[key]


def simulation_seconds(scene: dict, replicas: int = 1, card: str | None = None) -> float:
    """Estimated wall seconds of one ``fiberpipe simulate`` of ``scene`` (a workflow scene mapping) run with
    ``replicas`` systems of its size in one launch set (a batch)."""
    model = scene.get("model", "rigid")
    backend = scene.get("backend", "numpy")
    if backend == "auto":
        backend = "cpu"  # what auto resolves to where the engines build (Model.resolve)
    precision = scene.get("precision", "float64")
    n = _rows(scene)
    steps = round(float(scene["t_end"]) / float(scene["dt"]))
    batched = replicas > 1 and batch_measured(backend, model, precision, card)
    cost = step_cost(backend, model, precision, batched, card)
    phi = float(scene.get("volume_fraction", 0.05))
    factor = step_factor(scene, backend) if model == "rigid" else 1.0
    floc = n * flocculation_seconds(scene, backend) if model == "flexible" else 0.0
    if backend == "numpy" or not batched:  # replicas one after another: each pays the fixed cost
        return factor * steps * replicas * (cost.seconds_per_step(n, phi) + floc)
    return factor * steps * (cost.seconds_per_step(n * replicas, phi) + replicas * floc)


def batch_measured(backend: str, model: str, precision: str, card: str | None = None) -> bool:
    """Whether a batch of ``model`` on ``backend`` has a measured step cost of its own. Where it has none (the linked
    fibers' device step, one block a replica, is not measured on a card) a batch is estimated as its members one
    after another: an upper bound, since its replicas run concurrently."""
    if backend in ("numpy", "cpu", "auto"):
        return True  # numpy: the members' sum by design; cpu: one call over all replicas' fibers
    return (backend, card or CARD_OF_BACKEND.get(backend, ""), model, precision, True) in CALIBRATION


def step_factor(scene: dict, backend: str) -> float:
    """The product of the ``STEP_FACTORS`` of ``backend`` that apply to a rigid ``scene`` (a batch steps at the pace
    of its smallest Pe)."""
    factors = STEP_FACTORS.get(backend, {})
    pe = scene.get("peclet", 0.0)
    smallest_pe = min(float(p) for p in pe) if isinstance(pe, list) else float(pe)
    applies = {"split": scene.get("integrator", "ab2") == "split",
               "brownian": scene.get("brownian", True) and smallest_pe < 1.0,
               "inertial": float(scene.get("mass", 0.0) or 0.0) > 0.0}
    out = 1.0
    for name, value in factors.items():
        if applies[name]:
            out *= value
    return out
