"""Strict YAML for every user input (scene files, workflow scenes, ``analyze --name value``).

Differences from ``yaml.safe_load``, each of which was a silent wrong answer before:

* numbers in any spelling: ``1e9``, ``1E-5``, ``2.5e3`` are floats (YAML 1.1, and so PyYAML, reads them as text);
* a key given twice in one mapping is an error naming both lines, not "the last one wins";
* a file that is not text (binary, not UTF-8) or too large is refused with its name, never decoded half-way.

Errors are ``YamlInputError`` (a ValueError) with one line naming the file and, where known, the line.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import yaml

MAX_BYTES = 16 * 1024 * 1024
"""Largest YAML input read (scene files are a few hundred bytes)."""

_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


class YamlInputError(ValueError):
    """A YAML input that cannot be used; the message names the source (file) and the line."""


class StrictLoader(yaml.SafeLoader):
    """SafeLoader with exponent floats and duplicate keys refused (module docstring)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
            seen: dict = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node.start_mark.line + 1)
                except TypeError:  # unhashable key: let the base class report it
                    continue
                if first != key_node.start_mark.line + 1:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r} (first on line {first}); give each key once",
                        key_node.start_mark)  # fmt: skip
        return super().construct_mapping(node, deep=deep)


StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789."))


def _describe(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return f"{where}{problem}"


def parse_text(text: str, source: str = "<text>"):
    """Parse YAML text strictly; raises YamlInputError naming ``source`` and the line."""
    try:
        return yaml.load(text, Loader=StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        raise YamlInputError(f"{source}: not valid YAML ({_describe(exc)})") from None
    except RecursionError:
        raise YamlInputError(f"{source}: not valid YAML (nested too deeply)") from None


def parse_value(text: str):
    """One command-line value (``--start 1e9``, ``--directions y``, ``--max_fibers null``) parsed like the scene."""
    try:
        return yaml.load(text, Loader=StrictLoader)  # noqa: S506
    except yaml.YAMLError as exc:
        raise ValueError(_describe(exc)) from None


def read_file(path) -> object:
    """Read and parse a YAML file; refuses a missing path, a directory or device, a binary or huge file."""
    path = Path(path)
    if str(path) == "":
        raise YamlInputError("empty file name")
    if not path.exists():
        raise YamlInputError(f"{path}: file not found")
    if path.is_dir():
        raise YamlInputError(f"{path}: is a directory, not a YAML file")
    if not path.is_file():
        raise YamlInputError(f"{path}: is not a regular file (a device or pipe?)")
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise YamlInputError(f"{path}: {size} bytes is too large for a YAML input (at most {MAX_BYTES})")
        data = path.read_bytes()
    except OSError as exc:
        raise YamlInputError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    nul = data.find(b"\x00")
    if nul >= 0:
        raise YamlInputError(f"{path}: is a binary file (NUL byte at offset {nul}), not YAML text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise YamlInputError(f"{path}: is not UTF-8 text (byte {data[exc.start]:#04x} at offset {exc.start}); a scene"
                             f" file is YAML text") from None  # fmt: skip
    return parse_text(text, str(path))


def as_number(value, integer: bool = False):
    """A number given by a user (``value`` as YAML or the command line gives it): ``(number, "")``, or ``(None,
    what it must be)``: "number" (text that is plainly a number counts, since PyYAML reads 1e-5 without a dot as
    text; a boolean does not), "finite", "whole" (with ``integer``). The callers word the error in their own
    terms (scene keys: ConfigError, analysis parameters: AnalysisError)."""
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None, "number"
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an integer beyond the float range
        finite = False
    if not finite:
        return None, "finite"
    if integer and int(value) != value:
        return None, "whole"
    return (int(value) if integer else value), ""
