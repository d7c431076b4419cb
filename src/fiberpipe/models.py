"""The simulated models as objects: what differs between rigid and linked fibers, in one place per model.

* ``rigid``: Brownian rigid spherocylinders (thesis Ch. 2-3); the inertial variant of appendix A is its option
  ``mass > 0`` (engine/inertial.py), not a model of its own.
* ``flexible``: non-Brownian linked spherocylinders (Ch. 2, 4).

A ``Model`` owns its scene schema (``schema``: a config mapping -> validated scene, defaults included; the
schemas themselves live in scene.py, whose ``SCHEMAS`` is the same mapping), its state class (checkpoints load
into it), its initial state, its run log (which terms a scene uses and why) and its backends (``backend(name)``,
and what ``backend: auto`` means for a scene). Code above this layer (the run loop in simulation.py, the
stability probes, the CLI, benchmarks) asks ``model_of(scene)`` instead of testing the model's name; code below it
(physics, engine, io, backends) never imports it. tests/test_structure.py checks the import graph is acyclic.
"""
from __future__ import annotations

import importlib
import warnings
from dataclasses import dataclass
from typing import Callable

from . import scene as scene_schemas
from .engine import flexible as flexible_engine
from .engine import initial as rigid_initial
from .engine import plan as rigid_plan
from .engine.state import State
from .io.checkpoint import load_checkpoint


@dataclass(frozen=True)
class Model:
    """One kind of simulated fiber: schema, state, initial state, run log and backends (see the module doc)."""

    name: str
    schema: Callable  # config mapping -> validated scene (scene.SCHEMAS[name])
    state_class: type
    initial_state: Callable  # scene -> its initial state (every replica from its own seed)
    run_log: Callable  # scene -> list of lines, one per modelling decision with its reason
    backends: dict  # backend name -> (module of fiberpipe.backends, class name)
    cpu_engine: tuple  # (module of fiberpipe.backends, function): builds and loads the compiled CPU engine
    # (raises cpu_build.EngineUnavailable); ``auto`` prefers the engine wherever it builds

    def backend(self, name: str):
        """The backend class called ``name`` for this model (ValueError naming the allowed ones; RuntimeError where
        it cannot load here, e.g. cupy without a GPU)."""
        if name not in self.backends:
            raise ValueError(f"unknown backend {name!r} for model {self.name!r}; allowed: "
                             + ", ".join(repr(b) for b in self.backends))
        module, cls = self.backends[name]
        try:
            return getattr(importlib.import_module(f"fiberpipe.backends.{module}"), cls)
        except ImportError as exc:  # cupy missing or no GPU
            if name == "numpy":
                raise
            raise RuntimeError(f"backend {name!r} is unavailable here: {exc}") from exc

    def resolve(self, scene) -> str:
        """The backend ``scene`` runs on: its ``backend`` key with ``auto`` and an unbuildable ``cpu`` resolved
        (``cpu`` where the compiled engine builds here, else ``numpy`` with a one-line notice)."""
        name = scene.backend
        if name not in ("cpu", "auto"):
            return name
        from .backends.cpu_build import EngineUnavailable

        module, function = self.cpu_engine
        try:
            getattr(importlib.import_module(f"fiberpipe.backends.{module}"), function)()
        except EngineUnavailable as exc:
            warnings.warn(f"backend {name!r}: {exc}; running on the NumPy backend instead")
            return "numpy"
        return "cpu"

    def load_state(self, checkpoint_file):
        """(state, frame_index, series_index, extra) of a checkpoint written by io.checkpoint.save_checkpoint."""
        return load_checkpoint(checkpoint_file, self.state_class)


RIGID = Model(
    name="rigid", schema=scene_schemas.SCHEMAS["rigid"], state_class=State, initial_state=rigid_initial.initial_state,
    run_log=rigid_plan.model_plan,
    backends={"numpy": ("numpy_backend", "NumpyBackend"), "cupy": ("cupy_backend", "CupyBackend"),
              "cpu": ("cpu_backend", "CpuBackend")},
    cpu_engine=("cpu_build", "load_engine"),  # kernels/host_engine.cpp, with or without inertia
)
FLEXIBLE = Model(
    name="flexible", schema=scene_schemas.SCHEMAS["flexible"], state_class=flexible_engine.FlexibleState,
    initial_state=flexible_engine.initial_flexible_state, run_log=flexible_engine.model_plan,
    backends={"numpy": ("numpy_flexible", "NumpyFlexibleBackend"), "cupy": ("cupy_flexible_step", "DeviceStepFlexibleBackend"),
              "cpu": ("cpu_flexible", "CpuFlexibleBackend")},
    cpu_engine=("cpu_flexible", "load_flexible_engine"),  # kernels/host_flexible.cpp
)
MODELS = {m.name: m for m in (RIGID, FLEXIBLE)}
"""The registry: a scene's ``model`` key -> its Model."""


def model_of(scene) -> Model:
    """The Model of a validated scene (its ``model`` attribute)."""
    return MODELS[scene.model]


def initial_state(scene):
    """The scene's initial state, from its model."""
    return model_of(scene).initial_state(scene)


def resolve(scene) -> str:
    """The backend a scene runs on (Model.resolve)."""
    return model_of(scene).resolve(scene)


def backend_for(scene, state=None):
    """The backend a scene asks for (its ``backend`` key, resolved), started from ``state`` (default: the scene's
    initial state)."""
    model = model_of(scene)
    return model.backend(model.resolve(scene))(scene, model.initial_state(scene) if state is None else state)
