"""The plan as tables: what the rules read (written by the Snakefile at parse time, checked when read back).

``write(plan, directory, card)`` writes ``directory/``:

==========================  ===============================================================================
``simulations.tsv``         one row per simulation: its point, seed, parent simulation, trajectory, batch and
                            replica, backend, N, the estimated seconds (fiberpipe.cost) and the scene (JSON)
``batches.tsv``             one row per batch: its members (replica r = the r-th), the ``-o`` of its run, backend,
                            N of all replicas, estimated seconds, the batch's scene (JSON)
``points.tsv``              one row per point: its simulations and its parameters (JSON)
``analyses.tsv``            one row per analysis: point, kind, output file, the trajectories it reads, and the
                            arguments of ``fiberpipe analyze`` (one shell-quoted string)
``figures.tsv``             one row per figure: the plot module that draws it (fiberpipe.plots registry), its
                            title, scale line and options (JSON), and its table of points
``figure_inputs.tsv``       one row per file a figure reads (an analysis output or a trajectory)
``figures/FIG.tsv``         the points of figure FIG: one row each, the columns of its parameters, its group
                            columns and ``file_KIND`` (analysis outputs) / ``traj`` (a snapshot's trajectory);
                            the plot module's ``--points`` (fiberpipe.plots.common.read_points)
==========================  ===============================================================================

A file is rewritten only when its text changes (atomically), so re-planning the same config touches nothing and a
changed figure input re-makes only that figure. ``read(directory)`` checks every table against :data:`SCHEMA`
(columns and types) and their references (parents, batch members, analysis inputs, figure inputs), raising
ValueError naming the table, the row and the column.
"""
from __future__ import annotations

import csv
import io
import json
import os
import shlex
from dataclasses import dataclass

from fiberpipe.cost import simulation_seconds

SCHEMA = {
    "simulations": {"sim": str, "point": str, "seed": int, "parent": str, "traj": str, "batch": str, "replica": int,
                    "backend": str, "n_fibers": int, "seconds": float, "scene": dict},
    "batches": {"batch": str, "members": list, "traj": str, "backend": str, "n_fibers": int, "seconds": float,
                "scene": dict},
    "points": {"point": str, "sims": list, "parameters": dict},
    "analyses": {"point": str, "kind": str, "output": str, "trajs": list, "args": str},
    "figures": {"figure": str, "module": str, "title": str, "scale": str, "options": dict, "points": str},
    "figure_inputs": {"figure": str, "kind": str, "file": str},
}
"""Table -> column -> type (str, int, float; list and dict as JSON). Empty cells are None (optional values)."""
KEYS = {"simulations": ("sim",), "batches": ("batch",), "points": ("point",), "analyses": ("point", "kind"),
        "figures": ("figure",), "figure_inputs": ("figure", "file")}


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    if isinstance(value, float):
        return repr(value)
    return str(value)


def tsv_text(columns, rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, delimiter="\t", lineterminator="\n", quoting=csv.QUOTE_MINIMAL)
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def write_text(path: str, text: str) -> bool:
    """Write ``text`` to ``path`` unless it holds it already (atomic replace); True when written."""
    try:
        with open(path) as fh:
            if fh.read() == text:
                return False
    except FileNotFoundError:
        pass
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)
    return True


def figure_point_columns(points: list[dict]) -> tuple[list[str], list[dict]]:
    """The columns and rows of a figure's points table: every parameter and group column, then ``file_KIND`` per
    analysis kind and ``traj``."""
    columns, kinds = [], []
    flat = []
    for p in points:
        r = {k: v for k, v in p.items() if k not in ("files", "traj")}
        for k in r:
            if k not in columns:
                columns.append(k)
        for kind, path in p.get("files", {}).items():
            r[f"file_{kind}"] = path
            if kind not in kinds:
                kinds.append(kind)
        if "traj" in p:
            r["traj"] = p["traj"]
        flat.append(r)
    columns += [f"file_{k}" for k in kinds] + (["traj"] if any("traj" in p for p in points) else [])
    return columns, flat


def tables(plan, directory: str, modules: dict[str, str], card: str | None = None) -> dict[str, str]:
    """Path -> text of every table of ``plan`` (``modules``: figure id -> plot module, fiberpipe.plots.figure_modules)."""
    directory = directory.rstrip("/")
    sims = []
    for name, s in plan.sims.items():
        batch = plan.batch_of.get(name)
        sims.append({"sim": name, "point": s.point, "seed": int(s.scene["seed"]), "parent": s.parent, "traj": plan.traj(name),
                     "batch": batch, "replica": plan.batches[batch].index(name) if batch else None,
                     "backend": s.scene["backend"], "n_fibers": int(s.scene["n_fibers"]),
                     "seconds": simulation_seconds(s.scene, 1, card), "scene": s.scene})
    batches = []
    for batch, members in plan.batches.items():
        first = plan.sims[members[0]].scene
        batches.append({"batch": batch, "members": members, "traj": plan.batch_traj(batch), "backend": first["backend"],
                        "n_fibers": sum(int(plan.sims[m].scene["n_fibers"]) for m in members),
                        "seconds": simulation_seconds(first, len(members), card), "scene": plan.batch_scene(batch)})
    points = [{"point": p, "sims": names, "parameters": plan.point_meta[p]} for p, names in plan.points.items()]
    analyses = [{"point": p, "kind": k, "output": plan.analysis(p, k), "trajs": plan.trajs(p),
                 "args": shlex.join(plan.analysis_args(p, k))} for p, k in sorted(plan.analyses)]
    figures, inputs, out = [], [], {}
    for fig, spec in plan.figures.items():
        table = f"{directory}/figures/{fig}.tsv"
        figures.append({"figure": fig, "module": modules[fig], "title": spec["title"], "scale": spec["scale"],
                        "options": spec["options"], "points": table})
        files = {}
        for p in spec["points"]:
            files.update({path: kind for kind, path in p.get("files", {}).items()})
            if "traj" in p:
                files[p["traj"]] = "traj"
        inputs += [{"figure": fig, "kind": kind, "file": path} for path, kind in sorted(files.items())]
        out[table] = tsv_text(*figure_point_columns(spec["points"]))
    for name, rows in (("simulations", sims), ("batches", batches), ("points", points), ("analyses", analyses),
                       ("figures", figures), ("figure_inputs", inputs)):
        out[f"{directory}/{name}.tsv"] = tsv_text(SCHEMA[name], rows)
    return out


def write(plan, directory: str, modules: dict[str, str], card: str | None = None) -> list[str]:
    """Write the tables of ``plan`` under ``directory``; returns the paths written (changed)."""
    return [path for path, text in tables(plan, directory, modules, card).items() if write_text(path, text)]


# ---- reading ---------------------------------------------------------------------------------------------------------
def _parse(table: str, line: int, column: str, kind, text: str):
    if text == "":
        return None
    try:
        if kind is int:
            return int(text)
        if kind is float:
            return float(text)
        if kind in (list, dict):
            value = json.loads(text)
            if not isinstance(value, kind):
                raise ValueError(f"not a JSON {kind.__name__}")
            return value
        return text
    except ValueError as exc:
        raise ValueError(f"plan table {table}.tsv, line {line}, column {column}: {text[:60]!r} is not a {kind.__name__}"
                         f" ({exc})") from None


def read_table(path: str, name: str) -> list[dict]:
    """The rows of table ``name`` (:data:`SCHEMA`) at ``path``, typed; ValueError on a missing column or a bad cell."""
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh, delimiter="\t")
        missing = [c for c in SCHEMA[name] if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"plan table {path}: missing column(s) {', '.join(missing)}")
        rows = [{c: _parse(name, k + 2, c, kind, r[c]) for c, kind in SCHEMA[name].items()} for k, r in enumerate(reader)]
    seen = set()
    for k, r in enumerate(rows):
        key = tuple(r[c] for c in KEYS[name])
        if None in key or key in seen:
            raise ValueError(f"plan table {path}, line {k + 2}: key {KEYS[name]} = {key} is empty or repeated")
        seen.add(key)
    return rows


@dataclass
class Tables:
    """The plan's tables keyed for the rules."""

    simulations: dict[str, dict]
    batches: dict[str, dict]
    points: dict[str, dict]
    analyses: dict[tuple[str, str], dict]
    figures: dict[str, dict]
    figure_inputs: dict[str, list[str]]

    def unbatched(self) -> list[str]:
        return [s for s, r in self.simulations.items() if not r["batch"]]

    def batched(self) -> list[str]:
        return [s for s, r in self.simulations.items() if r["batch"]]

    def member_file(self, sim: str) -> str:
        """The file replica r of ``sim``'s batch writes (fiberpipe.io.trajectory.replica_paths)."""
        r = self.simulations[sim]
        return os.path.join(os.path.dirname(self.batches[r["batch"]]["traj"]), f"traj_r{r['replica']:03d}.nc")


def read(directory: str) -> Tables:
    """Read and check every table under ``directory`` (:func:`write`'s)."""
    t = {name: read_table(os.path.join(directory, f"{name}.tsv"), name) for name in SCHEMA}
    sims = {r["sim"]: r for r in t["simulations"]}
    batches = {r["batch"]: r for r in t["batches"]}
    trajs = {r["traj"] for r in sims.values()}
    analyses = {(r["point"], r["kind"]): r for r in t["analyses"]}
    outputs = {r["output"] for r in analyses.values()}

    def fail(table, key, why):
        raise ValueError(f"plan table {table}.tsv, {key}: {why}")

    for name, r in sims.items():
        if r["parent"] and r["parent"] not in sims:
            fail("simulations", name, f"parent {r['parent']} is no simulation")
        if r["batch"] and (r["batch"] not in batches or batches[r["batch"]]["members"][r["replica"]] != name):
            fail("simulations", name, f"batch {r['batch']} replica {r['replica']} is not this simulation")
    for name, b in batches.items():
        if not b["members"] or any(sims.get(m, {}).get("batch") != name for m in b["members"]):
            fail("batches", name, "a member is missing from simulations.tsv or in another batch")
    for key, r in analyses.items():
        if not r["trajs"] or not set(r["trajs"]) <= trajs:
            fail("analyses", "/".join(key), "reads a trajectory no simulation writes")
    figure_inputs: dict[str, list[str]] = {}
    for r in t["figure_inputs"]:
        if r["file"] not in (trajs if r["kind"] == "traj" else outputs):
            fail("figure_inputs", f"{r['figure']} {r['file']}", "no simulation or analysis writes this file")
        figure_inputs.setdefault(r["figure"], []).append(r["file"])
    figures = {r["figure"]: r for r in t["figures"]}
    for fig in figure_inputs:
        if fig not in figures:
            fail("figure_inputs", fig, "is not in figures.tsv")
    for fig, r in figures.items():
        if not os.path.exists(r["points"]):
            fail("figures", fig, f"its table of points {r['points']} is missing")
    return Tables(sims, batches, {r["point"]: r for r in t["points"]}, analyses, figures, figure_inputs)
