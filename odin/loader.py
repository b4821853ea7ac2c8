"""Loads the generated functions.

Compiled path: the generated C is compiled once with the system C compiler into a cache keyed
by the SHA-256 of the source and the compile command, written atomically, then loaded with
casadi.external. Fallback: when no C compiler is found, the serialized CasADi functions are
deserialized and run in CasADi's virtual machine, with a warning.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.resources
import json
import os
import pathlib
import shutil
import subprocess
import tempfile
import warnings

import casadi as ca



def package_data(name: str) -> pathlib.Path:
    """Folder ``name`` (generated, scenarios): inside the installed package (a wheel carries
    them as odin/generated and odin/scenarios, read through importlib.resources), else at the
    top of the source tree beside the odin package (a clone, an editable install)."""
    packaged = importlib.resources.files(__package__) / name
    if packaged.is_dir():
        return pathlib.Path(str(packaged))
    return pathlib.Path(__file__).resolve().parent.parent / name


GENERATED = package_data("generated")
CFLAGS = ("-O2", "-fPIC", "-shared")


class CompilerMissingWarning(UserWarning):
    """No C compiler: the slower serialized functions are used."""


class CompileError(RuntimeError):
    """The C compiler failed; the message holds its command and output."""


def generated_dir() -> pathlib.Path:
    d = pathlib.Path(os.environ.get("ODIN_GENERATED", GENERATED))
    if not (d / "manifest.json").is_file():
        raise FileNotFoundError(
            f"no generated/manifest.json under {d}: the runtime reads odin/generated inside "
            "an installed package, else generated/ beside the odin package of a clone (or "
            "$ODIN_GENERATED); reinstall (`pip install .`), or run `make derive` in the clone")
    return d


@functools.lru_cache(maxsize=None)
def manifest() -> dict:
    return json.loads((generated_dir() / "manifest.json").read_text())


def generated_hash() -> str:
    """SHA-256 over every file of generated/, in sorted order of their relative paths."""
    h = hashlib.sha256()
    root = generated_dir()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def cache_dir() -> pathlib.Path:
    base = os.environ.get("ODIN_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "odin")
    return pathlib.Path(base)


def find_compiler():
    """The C compiler: $CC if set (it must exist), else cc, gcc or clang on PATH, else None."""
    cc = os.environ.get("CC")
    if cc:
        path = shutil.which(cc)
        if path is None:
            raise CompileError(f"CC={cc!r} is set but not found on PATH; unset CC or fix it")
        return path
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def compile_library(sigma: str, compiler: str) -> pathlib.Path:
    """Compile generated/<sigma>/odin_<sigma>.c into the cache (once per content hash)."""
    entry = manifest()["saturations"][sigma]
    src = generated_dir() / sigma / entry["sources"][0]
    code = src.read_bytes()
    cmd_id = " ".join((os.path.basename(compiler),) + CFLAGS)
    key = hashlib.sha256(code + b"\0" + cmd_id.encode()).hexdigest()[:24]
    target = cache_dir() / key / f"{entry['library']}.so"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
    os.close(fd)
    cmd = [compiler, *CFLAGS, str(src), "-o", tmp, "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        os.unlink(tmp)
        raise CompileError(f"compiling {src.name} failed ({' '.join(cmd)}), exit "
                           f"{proc.returncode}:\n{proc.stdout}{proc.stderr}")
    os.replace(tmp, target)  # atomic: a concurrent loader sees the old file or the whole new one
    return target


class Library:
    """The generated functions of one saturation function, compiled or serialized."""

    def __init__(self, sigma: str = None, backend: str = "auto"):
        m = manifest()
        sigma = sigma or m["default_saturation"]
        if sigma not in m["saturations"]:
            raise ValueError(f"saturation {sigma!r} is not generated; choose one of "
                             f"{sorted(m['saturations'])}")
        if backend not in ("auto", "compiled", "serialized"):
            raise ValueError(f"backend must be 'auto', 'compiled' or 'serialized': {backend!r}")
        self.sigma = sigma
        self.entry = m["saturations"][sigma]
        self.path = None
        if backend in ("auto", "compiled"):
            compiler = find_compiler()
            if compiler is None:
                if backend == "compiled":
                    raise CompileError("no C compiler found (set CC or install cc/gcc)")
                warnings.warn("no C compiler found (set CC or install gcc): using the "
                              "serialized CasADi functions, which run slower",
                              CompilerMissingWarning, stacklevel=2)
                backend = "serialized"
            else:
                self.path = compile_library(sigma, compiler)
                backend = "compiled"
        self.backend = backend
        self._cache = {}

    def function(self, name: str) -> ca.Function:
        if name not in self._cache:
            if name not in self.entry["functions"]:
                raise KeyError(f"no generated function {name!r}; have "
                               f"{sorted(self.entry['functions'])}")
            if self.backend == "compiled":
                f = ca.external(name, str(self.path))
            else:
                text = (generated_dir() / self.sigma /
                        self.entry["functions"][name]["serialized"]).read_text()
                body = "".join(l for l in text.splitlines() if not l.startswith("#"))
                f = ca.Function.deserialize(body)
            self._cache[name] = f
        return self._cache[name]

    def names(self, function: str, io: str, arg: str):
        """Ordered element names of input or output ``arg`` of ``function``."""
        for n, elements in self.entry["functions"][function][io]:
            if n == arg:
                return elements
        raise KeyError(f"{function} has no {io[:-1]} {arg!r}")


@functools.lru_cache(maxsize=None)
def library(sigma: str = None, backend: str = "auto") -> Library:
    return Library(sigma, backend)
