"""The package's structure: every module imports on its own, the import graph has no cycle (function-level imports
included, at module and at subpackage level), and the models' registry is the only place a model is chosen."""
from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

import pytest

from fiberpipe import models, scene

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "fiberpipe"
SMALL = {"n_fibers": 2, "aspect_ratio": 5, "volume_fraction": 1e-3}
NEEDS_CUPY = {"fiberpipe.backends.cupy_backend", "fiberpipe.backends.cupy_flexible", "fiberpipe.backends.cupy_flexible_step"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(SRC).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


MODULES = _modules()


def _targets(module: str, node: ast.AST) -> set[str]:
    """The package's modules an import statement loads (``from . import x`` loads x, not the package body)."""
    if isinstance(node, ast.Import):
        return {a.name for a in node.names if a.name in MODULES}
    package = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
    base = node.module or ""
    if node.level:
        anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
        base = ".".join(anchor + ([base] if base else []))
    out = set()
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        if sub in MODULES:
            out.add(sub)
        elif base in MODULES:
            out.add(base)
    return out


@functools.lru_cache(maxsize=1)
def import_graph() -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        nodes = (n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, (ast.Import, ast.ImportFrom)))
        graph[name] = set().union(*(_targets(name, n) for n in nodes)) - {name}
    return graph


def _subpackage(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2])


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of nodes, or None (depth-first search with colours)."""
    colour, stack = {}, []

    def visit(v):
        colour[v] = "grey"
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if colour.get(w) == "grey":
                return stack[stack.index(w):] + [w]
            if w not in colour:
                found = visit(w)
                if found:
                    return found
        colour[v] = "black"
        stack.pop()
        return None

    for v in sorted(graph):
        if v not in colour:
            found = visit(v)
            if found:
                return found
    return None


def test_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_module_import_graph_is_acyclic():
    assert find_cycle(import_graph()) is None


def test_subpackage_import_graph_is_acyclic():
    graph: dict[str, set[str]] = {}
    for module, targets in import_graph().items():
        graph.setdefault(_subpackage(module), set()).update(_subpackage(t) for t in targets)
    graph = {k: v - {k} for k, v in graph.items()}
    assert find_cycle(graph) is None


def test_layers_below_the_models_never_import_them():
    below = ("fiberpipe.physics", "fiberpipe.engine", "fiberpipe.io", "fiberpipe.backends", "fiberpipe.scene")
    offenders = [m for m, t in import_graph().items() if m.startswith(below) and "fiberpipe.models" in t]
    assert offenders == []


@pytest.mark.slow
def test_every_module_imports_on_its_own():
    """Each module in a clean fiberpipe namespace (the package's modules dropped from sys.modules in between)."""
    names = sorted(MODULES)
    script = (
        "import importlib, sys\n"
        f"names = {names!r}\nneeds_cupy = {sorted(NEEDS_CUPY)!r}\nbad = []\n"
        "for name in names:\n"
        "    for m in [m for m in sys.modules if m == 'fiberpipe' or m.startswith('fiberpipe.')]:\n"
        "        del sys.modules[m]\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except ImportError as exc:\n"
        "        if name not in needs_cupy:\n"
        "            bad.append(f'{name}: {exc!r}')\n"
        "    except Exception as exc:\n"
        "        bad.append(f'{name}: {exc!r}')\n"
        "print('\\n'.join(bad)); sys.exit(1 if bad else 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_registry_holds_each_models_schema():
    assert set(models.MODELS) == set(scene.SCHEMAS)
    for name, model in models.MODELS.items():
        assert model.name == name and model.schema is scene.SCHEMAS[name]
        assert model.schema({"model": name}).model == name  # each schema builds its model's scene


def test_an_unknown_model_is_one_clear_error():
    with pytest.raises(scene.ConfigError, match="'model'.*'rigid', 'flexible'.*'elastic'"):
        scene.build_scene({"model": "elastic"})


def test_model_backends_and_auto():
    rigid = scene.build_scene(dict(SMALL, backend="numpy"))
    assert models.model_of(rigid) is models.RIGID
    assert models.RIGID.backend("numpy").__name__ == "NumpyBackend"
    with pytest.raises(ValueError, match="unknown backend 'gpu' for model 'flexible'; allowed: 'numpy', 'cupy', 'cpu'"):
        models.FLEXIBLE.backend("gpu")
    flexible = scene.build_scene({"model": "flexible", "backend": "auto"})
    assert models.resolve(flexible) == "cpu"  # the compiled linked-fiber engine (its fallback: tests/test_cpu_flexible.py)


@pytest.mark.filterwarnings("ignore:the smallest box side")
def test_checkpoints_load_into_their_models_state(tmp_path):
    from fiberpipe.io.checkpoint import save_checkpoint

    for cfg in (SMALL, {"model": "flexible", "n_fibers": 2, "box": [80, 80, 80], "allow_small_box": True}):
        sc = scene.build_scene(cfg)
        model = models.model_of(sc)
        state = model.initial_state(sc)
        path = tmp_path / f"{sc.model}.npz"
        save_checkpoint(path, state, frame_index=1, series_index=2)
        loaded, frame_index, series_index, _ = model.load_state(path)
        assert type(loaded) is model.state_class and (frame_index, series_index) == (1, 2)
        for key, value in state.to_arrays().items():
            assert (loaded.to_arrays()[key] == value).all(), key
