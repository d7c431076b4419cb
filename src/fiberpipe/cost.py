"""What a simulation costs before it runs: a calibration table of measured step times per backend, card and model.

A step of a system of N fibers (all replicas of one launch together, N = R x n) takes about

    t_step = fixed + N / rate

where ``fixed`` is the latency floor (launches and host checks on a GPU, Python and array overhead on the CPU)
and ``rate`` the fiber-steps per second the hardware reaches on large systems. Both are read off the benchmark
tables of docs/benchmarks.md (each entry names its source row); a dense start (the phi = 0.5 lattice rows)
has its own rate, and volume fractions in between are interpolated linearly. The estimate is a planning figure,
good to a factor of about two: tests/test_cost.py holds it against a short measured run on the CPU.
"""
from __future__ import annotations

from dataclasses import dataclass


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
    if backend == "numpy" or not batched:  # replicas one after another: each pays the fixed cost
        return factor * steps * replicas * cost.seconds_per_step(n, phi)
    return factor * steps * cost.seconds_per_step(n * replicas, phi)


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
