"""Scenario files: TOML that can set any parameter of odin.params.Scenario.

Layout: an optional top-level ``preset`` (``"paper"`` by default, or ``"fast"``) gives the
starting values; then tables named like the Scenario groups override single fields:

    preset = "paper"
    [gains]
    k21 = 600.0
    [solver]
    t_final = 90.0

The departure tables [sensors], [actuators], [sea], [model_error] (odin.params, odin.departures)
are off by default; [draws] gives odin montecarlo ranges ("sensors.sigma_x" = [0.0, 0.5]).

Bounds, loads and the reference are numbers: changing the vehicle does not rescale them.
An unknown table or key, or a value of the wrong type, is an error naming the key and the file.
"""
from __future__ import annotations

import dataclasses
import json
import math
import numbers
import os
import re
import stat
import tomllib

from . import errors, params


class ScenarioFileError(errors.InputError):
    """A scenario file is unreadable, has an unknown key, or a value of the wrong type."""


_GROUPS = {f.name: f for f in dataclasses.fields(params.Scenario)}
_GROUP_TYPES = params.GROUP_TYPES   # the tables that set a group, and its class
GROUPS = frozenset(_GROUP_TYPES)     # the tables of a scenario file that set parameters
# shapes of the non-scalar fields: fixed-length tuples or lists of (time, value) pairs
_TUPLES = {("reference", "eta_d0"): 3, ("reference", "nu_d0"): 3, ("initial", "eta0"): 3,
           ("initial", "nu0"): 3, ("initial", "Xhat2_0"): 2}
_STEPS = {("reference", "tau_rd_steps"), ("reference", "tau_ud_steps")}


MAX_FILE_BYTES = 1 << 20   # a scenario file is a few hundred bytes; refuse anything over 1 MiB


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _convert(path, group, key, value, default):
    where = f"{path}: [{group}] {key}"
    if (group, key) in _TUPLES:
        n = _TUPLES[(group, key)]
        if not (isinstance(value, (list, tuple)) and len(value) == n
                and all(map(_is_number, value))):     # a tuple: Scenario.as_dict's
            raise ScenarioFileError(f"{where} must be a list of {n} numbers, got "
                                    f"{_short(value)}")
        return tuple(_float(where, v) for v in value)
    if (group, key) in _STEPS:
        ok = isinstance(value, (list, tuple)) and all(
            isinstance(s, (list, tuple)) and len(s) == 2 and all(map(_is_number, s))
            for s in value)
        if not ok:
            raise ScenarioFileError(f"{where} must be a list of [time, value] pairs, "
                                    f"got {_short(value)}")
        return tuple((_float(where, a), _float(where, b)) for a, b in value)
    if isinstance(default, bool):
        raise AssertionError("no boolean parameters")
    if (group, key) == ("controller", "sample_time"):
        if value is None:   # from a dict (as_dict of a continuous scenario); TOML has no null
            return None
        if not _is_number(value):
            raise ScenarioFileError(f"{where} must be a number of seconds, got {_short(value)}")
        return float(value)
    if (group, key) in (("controller", "substeps"), ("controller", "delay")):
        if not (isinstance(value, int) and not isinstance(value, bool)):
            raise ScenarioFileError(f"{where} must be an integer, got {_short(value)}")
        return value
    if isinstance(default, int) and not isinstance(default, bool) and key in (
            "max_num_steps", "seed", "components"):
        if not (isinstance(value, int) and not isinstance(value, bool)):
            raise ScenarioFileError(f"{where} must be an integer, got {_short(value)}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ScenarioFileError(f"{where} must be a string, got {_short(value)}")
        return value
    if not _is_number(value):
        raise ScenarioFileError(f"{where} must be a number, got {_short(value)}")
    return _float(where, value)


def _float(where, x):
    try:
        return float(x)
    except OverflowError:
        raise ScenarioFileError(f"{where} is too large for a double: {_short(x)}") from None


def _short(value):
    """A value as the file spells it (TOML's true and false, not Python's), at most 80
    characters."""
    r = ("true" if value else "false") if isinstance(value, bool) else repr(value)
    return r if len(r) <= 80 else r[:77] + "..."


def read_text(path, *, error=ScenarioFileError, name="scenario file", label=None) -> str:
    """The text of a TOML or CSV input file: a regular file of at most MAX_FILE_BYTES of
    UTF-8 (a leading byte-order mark skipped); anything else is ``error`` naming ``label``
    (the path by default) and what is wrong."""
    label = str(path) if label is None else label
    try:
        if not stat.S_ISREG(os.stat(path).st_mode) and not os.path.isdir(path):
            raise error(f"{label}: not a regular file (a device, a FIFO or a socket); give "
                        f"the {name} itself")     # a FIFO would block open() for ever
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise error(f"{label}: no such {name}") from None
    except IsADirectoryError:
        raise error(f"{label}: is a directory, not a {name}") from None
    except OSError as e:
        raise error(f"{label}: cannot be read ({e.strerror or e})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise error(f"{label}: larger than {MAX_FILE_BYTES} bytes (1 MiB); a {name} is a "
                    "few hundred bytes")
    try:
        return raw.decode("utf-8-sig")      # a leading byte-order mark is skipped
    except UnicodeDecodeError as e:
        raise error(f"{label}: not UTF-8 text (byte {e.start}); save the {name} as "
                    "UTF-8") from None


MAX_DEPTH = 32   # tables and arrays inside each other; a scenario file needs 3


def parse_toml(text, *, error=ScenarioFileError, label="<text>", hint="") -> dict:
    """The tables of a TOML text; invalid TOML is ``error`` naming ``label``, the key given
    twice when that is the fault, and ``hint``; so is nesting deeper than MAX_DEPTH (dotted
    headers [a.a.a...] nest without brackets, and every later repr would recurse)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        dup = _duplicate(text) if "overwrite" in str(e) else None
        raise error(f"{label}: not valid TOML: {dup or e}{hint}") from None
    except RecursionError:
        data = None
    if data is None or _depth(data) > MAX_DEPTH:
        raise error(f"{label}: nested more than {MAX_DEPTH} tables or arrays deep; not an "
                    f"input file of odin{hint}")
    return data


def _depth(value):
    """How deeply tables and arrays nest in ``value`` (a scalar 0), without recursion."""
    deepest, todo = 0, [(value, 0)]
    while todo:
        v, d = todo.pop()
        if isinstance(v, dict):
            v = list(v.values())
        if isinstance(v, list):
            d += 1
            deepest = max(deepest, d)
            if d <= MAX_DEPTH:
                todo.extend((x, d) for x in v)
    return deepest


def read_toml(path) -> dict:
    """The tables of the scenario file ``path`` (read_text, then parse_toml)."""
    return parse_toml(read_text(path), label=str(path))


def load(path) -> params.Scenario:
    """Read a scenario TOML file into a Scenario (not yet validated)."""
    return from_dict(read_toml(path), str(path))


_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"|\'[^\']*\'')
_HEADER = re.compile(r"^\[\[?\s*([A-Za-z0-9_.\"' -]+?)\s*\]\]?$")


def _duplicate(text):
    """'key k21 in [gains] is given twice (lines 2 and 3)' for the first key that a TOML text
    sets twice (tomllib says only "Cannot overwrite a value" and a position), else None.
    Reads the simple form of scenario files: [table] headers and ``key = value`` lines, an
    array's value over several lines (its rows are not headers)."""
    table, seen, depth = "", {}, 0
    for n, raw in enumerate(text.splitlines(), 1):
        # strings masked to their length first: a '#' inside one starts no comment
        masked = _STRINGS.sub(lambda m: '""'.ljust(len(m[0]), "_"), raw)
        cut = masked.find("#")
        line = (raw if cut < 0 else raw[:cut]).strip()
        bare = _STRINGS.sub('""', line)      # brackets inside strings do not nest
        if depth > 0:                       # inside a multi-line array
            depth += bare.count("[") - bare.count("]")
            continue
        head = _HEADER.match(line)
        if head:
            table = ".".join(p.strip().strip('"\'') for p in head[1].split("."))
            continue
        if "=" not in line:
            continue
        name, value = line.split("=", 1)
        bare_value = _STRINGS.sub('""', value)
        depth = max(0, bare_value.count("[") - bare_value.count("]"))
        key = ".".join(p.strip().strip('"\'') for p in name.split("."))
        full = f"{table}.{key}" if table else key
        if full in seen:
            where = f" in [{table}]" if table else ""
            return f"key {key!r}{where} is given twice (lines {seen[full]} and {n})"
        seen[full] = n
    return None


def from_dict(data: dict, path="<dict>") -> params.Scenario:
    """A Scenario from the tables of a scenario file (or Scenario.as_dict()), not yet
    validated; ScenarioFileError naming ``path`` and the key for anything else."""
    if not isinstance(data, dict):
        raise ScenarioFileError(f"{path}: a scenario is a table (a dict of groups): got "
                                f"{type(data).__name__}")
    data = dict(data)
    preset = data.pop("preset", "paper")
    _draw_items(data.pop("draws", {}), path)   # read by odin montecarlo (load_draws)
    data.pop("mission", None)   # applied by odin.cli (it needs the options too; odin.mission)
    if not isinstance(preset, str) or preset not in params.PRESETS:
        raise ScenarioFileError(f"{path}: preset must be one of {sorted(params.PRESETS)}, "
                                f"got {_short(preset)}")
    base = params.PRESETS[preset]()
    changes = {}
    for group, table in data.items():
        if group not in _GROUP_TYPES:
            raise ScenarioFileError(f"{path}: unknown key {group!r}; the tables are "
                                    f"{sorted(_GROUP_TYPES | {'draws': 0, 'mission': 0})} "
                                    "and the key 'preset'")
        if not isinstance(table, dict):
            raise ScenarioFileError(f"{path}: {group!r} must be a table [{group}]")
        current = getattr(base, group)
        fields = {f.name for f in dataclasses.fields(current)}
        vals = {}
        for key, value in table.items():
            if (group, key) in params.RENAMED_FIELDS:
                raise ScenarioFileError(f"{path}: [{group}] {key} is now "
                                        f"{params.RENAMED_FIELDS[group, key]}")
            if key not in fields:
                raise ScenarioFileError(f"{path}: unknown key {key!r} in [{group}]; known: "
                                        f"{sorted(fields)}")
            vals[key] = _convert(path, group, key, value, getattr(current, key))
        changes[group] = vals
    return base.replace(**changes)


def _draw_items(table, path):
    """[draws]: "group.key" = [lo, hi] ranges of the departures a Monte Carlo sweep draws
    uniformly -> ["group.key=lo:hi", ...] (checked further by odin.montecarlo.parse_draws)."""
    if not isinstance(table, dict):
        raise ScenarioFileError(f"{path}: 'draws' must be a table [draws]")
    out = []
    for key, value in table.items():
        if not (isinstance(value, list) and len(value) == 2 and all(map(_is_number, value))):
            raise ScenarioFileError(f"{path}: [draws] {key} must be [lo, hi], got "
                                    f"{_short(value)}")
        lo, hi = (_float(f"{path}: [draws] {key}", v) for v in value)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ScenarioFileError(f"{path}: [draws] {key} needs finite lo <= hi: got "
                                    f"[{lo!r}, {hi!r}]")
        out.append(f"{key}={lo!r}:{hi!r}")
    return out


def load_draws(path):
    """The [draws] table of a scenario file as ["group.key=lo:hi", ...] (empty without one)."""
    return _draw_items(read_toml(path).get("draws", {}), str(path))


def to_toml(s: params.Scenario, preset="paper") -> str:
    """Write every parameter of a scenario as a TOML scenario file."""
    params.check_groups(s)
    lines = [f'preset = "{preset}"']
    for group in _GROUP_TYPES:
        lines.append(f"\n[{group}]")
        for f in dataclasses.fields(getattr(s, group)):
            if getattr(getattr(s, group), f.name) is None:   # TOML has no null: omitted = None
                continue
            lines.append(f"{f.name} = {toml_value(getattr(getattr(s, group), f.name))}")
    return "\n".join(lines) + "\n"


def toml_value(v):
    """A value of a scenario file as TOML text: a boolean, an integer, a number (inf and nan
    included), a string (a TOML basic string: JSON's escapes, DEL escaped too, other
    non-ASCII as it is), or a list or tuple of them."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, numbers.Real):
        return repr(float(v))       # repr gives inf, -inf and nan, TOML's spellings
    raise ScenarioFileError(f"a value of type {type(v).__name__} has no TOML form")


def toml_table(name, table):
    """``table`` as the TOML text of [name], its sub-tables as [name.key] (a [mission] table,
    say); keys that are not bare are quoted, None values left out."""
    def key(k):
        if not isinstance(k, str):
            raise ScenarioFileError(f"[{name}]: a key must be text: got {k!r}")
        return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else toml_value(k)
    lines = [f"[{name}]"] + [f"{key(k)} = {toml_value(v)}" for k, v in table.items()
                             if v is not None and not isinstance(v, dict)]
    for k, v in table.items():
        if isinstance(v, dict):
            lines += ["", toml_table(f"{name}.{key(k)}", v).rstrip("\n")]
    return "\n".join(lines) + "\n"
