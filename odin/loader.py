"""Loads the generated functions.

Compiled path: the generated C is compiled once with the system C compiler into a cache keyed
by the SHA-256 of the source and the compile command, written atomically, then loaded with
casadi.external. Fallback: when no C compiler is found, the serialized CasADi functions are
deserialized and run in CasADi's virtual machine, with a warning.

The cache is verified: the size and SHA-256 of each compiled library are recorded beside it at
compile time (``<library>.so.json``) and checked before it is loaded, so a truncated or
garbage file never reaches dlopen (it would end the process with SIGBUS); a bad one is rebuilt.
A compiler that reports success without writing a library is a CompileError. A cache folder
that cannot be written (read-only, a file) falls back to a temporary folder, and failing that
to the serialized functions, with a warning. Compilation holds a lock file in the cache entry,
so concurrent processes compile once and never see a half-written library. The C source and
the serialized files are checked against the SHA-256 hashes in generated/manifest.json.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.resources
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import warnings

try:
    import fcntl
except ImportError:        # not POSIX: no lock, os.replace still keeps each file whole
    fcntl = None

import casadi as ca

from . import errors
from .errors import cache_dir  # noqa: F401 - the compiled libraries live there


def package_data(name: str) -> pathlib.Path:
    """Folder ``name`` (generated, scenarios): inside the installed package (a wheel carries
    them as odin/generated and odin/scenarios, read through importlib.resources), else at the
    top of the source tree beside the odin package (a clone, an editable install)."""
    packaged = importlib.resources.files(__package__) / name
    if packaged.is_dir():
        return pathlib.Path(str(packaged))
    return pathlib.Path(__file__).resolve().parent.parent / name


GENERATED = package_data("generated")
# -fno-semantic-interposition: CasADi's helpers (casadi_sq, ...) are global functions of the
# generated file, and in a shared library built with -fPIC every call to them went through the
# PLT; with the option the compiler inlines them: 4 % less time per right-hand side, and on
# x86-64 (no fused multiply-add in the portable instruction set) the same numbers bit for bit
# (tests/test_plumbing.py). A compiler that refuses the option gets PORTABLE.
CFLAGS = ("-O2", "-fno-semantic-interposition", "-fPIC", "-shared")
PORTABLE = ("-O2", "-fPIC", "-shared")


class CompilerMissingWarning(UserWarning):
    """No C compiler: the slower serialized functions are used."""


class NotGeneratedError(errors.InputError, ValueError):
    """A saturation function or backend that generated/ does not have (exit 2)."""


class CompileError(errors.RunError):
    """The C compiler failed; the message holds its command and output (``output``: what the
    compiler printed)."""
    output = ""


class CompilerSettingError(CompileError, errors.InputError):
    """$CC is set but names no executable: bad input (exit 2), never passed over for another
    compiler or the serialized functions."""


class CacheWarning(UserWarning):
    """The compile cache was bad or unusable: rebuilt, moved to a temporary folder, or the
    serialized functions are used."""


class CasadiVersionWarning(UserWarning):
    """The serialized functions were written by another CasADi than the installed one: the
    compiled code is used instead."""


class GeneratedFileError(errors.RunError):
    """A file of generated/ does not match the SHA-256 hash the manifest records for it."""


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


def substeps_max(saturation):
    """The most controller sub-steps the generated step function of ``saturation`` takes
    (derive/sampled.py), or None for a saturation the manifest does not know."""
    return manifest()["saturations"].get(saturation, {}).get("substeps_max")


def generated_hash() -> str:
    """SHA-256 over every file of generated/, in sorted order of their relative paths."""
    h = hashlib.sha256()
    root = generated_dir()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def verified_bytes(path: pathlib.Path, expected: str | None) -> bytes:
    """The bytes of a generated file, checked against its manifest hash (when recorded)."""
    data = path.read_bytes()
    if expected is not None and _sha256(data) != expected:
        raise GeneratedFileError(
            f"{path} does not match generated/manifest.json (SHA-256 {_sha256(data)[:16]}..., "
            f"expected {expected[:16]}..., {len(data)} bytes): the file is damaged or was "
            "edited; restore it (git checkout generated/) or run `make derive`")
    return data




def find_compiler():
    """The C compiler: $CC if set (it must exist), else cc, gcc or clang on PATH, else None."""
    cc = os.environ.get("CC")
    if cc:
        path = shutil.which(cc)
        if path is None:
            where = ("not an executable file" if os.sep in cc or os.path.exists(cc) else
                     "not found on PATH")
            if len(cc.split()) > 1 and shutil.which(cc.split()[0]):
                raise CompilerSettingError(
                    f"CC={cc!r} is a command with arguments: odin runs $CC alone, with its own "
                    f"options; set CC to the compiler alone (e.g. CC={cc.split()[0]}) or unset "
                    "it")
            raise CompilerSettingError(f"CC={cc!r} is set but {where}; unset CC or fix it")
        return path
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _record_path(lib: pathlib.Path) -> pathlib.Path:
    return lib.with_name(lib.name + ".json")


def cached_library_ok(lib: pathlib.Path, source_sha256: str = None, name: str = None,
                      functions=None) -> bool:
    """True when ``lib`` exists and matches the size and SHA-256 recorded when it was built,
    and (when given) the record says it is the library wanted: built from the source of
    SHA-256 ``source_sha256``, named ``name``, exporting ``functions``. A valid library with
    its valid record copied over another one passes the first check, not the second."""
    try:
        rec = json.loads(_record_path(lib).read_text())
        size = lib.stat().st_size
        if size != rec["bytes"] or size == 0:
            return False
        if source_sha256 is not None and rec.get("source_sha256") != source_sha256:
            return False
        if name is not None and rec.get("library") != name:
            return False
        if functions is not None and rec.get("functions") != sorted(functions):
            return False
        return _sha256(lib.read_bytes()) == rec["sha256"]
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _record(lib: pathlib.Path) -> dict:
    try:
        rec = json.loads(_record_path(lib).read_text())
        return rec if isinstance(rec, dict) else {}
    except (OSError, ValueError):
        return {}


@contextlib.contextmanager
def _locked(folder: pathlib.Path):
    """An exclusive lock on folder/.lock (held by one process at a time)."""
    if fcntl is None:
        yield
        return
    with open(folder / ".lock", "a") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


# the first bytes of a shared library: ELF on Linux, Mach-O (64-bit or universal) on macOS
_LIBRARY_MAGIC = {"linux": (b"\x7fELF",), "darwin": (b"\xcf\xfa\xed\xfe", b"\xca\xfe\xba\xbe")}


def _looks_like_library(data: bytes) -> bool:
    """Non-empty, and starting with the platform's shared-library magic where it is known."""
    magic = _LIBRARY_MAGIC.get(sys.platform)
    return bool(data) and (magic is None or data.startswith(magic))


def _announce(folder):
    print(f"compiling generated C once, cached in {folder}", file=sys.stderr, flush=True)


def compile_library(saturation: str, compiler: str, base: pathlib.Path = None) -> pathlib.Path:
    """Compile generated/<saturation>/odin_<saturation>.c into the cache (once per content hash) and
    return the verified library. Raises OSError when the cache folder cannot be written."""
    entry = manifest()["saturations"][saturation]
    src = generated_dir() / saturation / entry["sources"][0]
    code = verified_bytes(src, entry.get("sources_sha256", {}).get(src.name))
    return compile_first(src, code, entry["library"], compiler, base, (CFLAGS, PORTABLE),
                         functions=sorted(entry["functions"]))


REFUSED = "refused.json"    # in a cache folder: the compiler refused that folder's options


def compile_first(src, code, name, compiler, base, flag_sets, functions=()):
    """compile_source with the first of ``flag_sets`` the compiler takes. A set is given up
    for the next one when the compiler's output names one of its options that the next set
    lacks (the compiler refuses them); the refusal is recorded in that set's cache folder with
    the compiler's identity, so that later processes go straight to the next set until the
    compiler changes. Any other failure is raised as it is."""
    base = cache_dir() if base is None else base
    for flags, then in zip(flag_sets, flag_sets[1:]):
        if flags == then:
            continue
        record = base / _cache_key(code, compiler, flags) / REFUSED
        if _refused(record, compiler):
            continue
        try:
            return compile_source(src, code, name, compiler, base, flags, functions)
        except CompileError as e:
            named = {f.split("=")[0] for f in flags if f not in then}
            if not any(o in e.output for o in named):
                raise
            with contextlib.suppress(OSError):   # only an optimization: tried again next time
                record.write_text(json.dumps(dict(_compiler_identity(compiler),
                                                  output=e.output[-2000:]), indent=1) + "\n")
    return compile_source(src, code, name, compiler, base, flag_sets[-1], functions)


def _compiler_identity(compiler) -> dict:
    path = os.path.realpath(compiler)
    st = os.stat(path)
    return {"compiler": path, "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _refused(record, compiler) -> bool:
    try:
        rec = json.loads(record.read_text())
        return {k: rec.get(k) for k in ("compiler", "size", "mtime_ns")} == \
            _compiler_identity(compiler)
    except (OSError, ValueError, AttributeError):
        return False


def _cache_key(code: bytes, compiler: str, flags) -> str:
    cmd_id = " ".join((os.path.basename(compiler),) + tuple(flags))
    return hashlib.sha256(code + b"\0" + cmd_id.encode()).hexdigest()[:24]


def compile_source(src: pathlib.Path, code: bytes, name: str, compiler: str,
                   base: pathlib.Path = None, flags=None, functions=()) -> pathlib.Path:
    """Compile the C file ``src`` (whose bytes are ``code``) into the verified cache as
    ``<name>.so`` (once per content hash and command) and return the library: the path of the
    generated code and of the runtime's own C (odin/csrc/). Raises OSError when the cache
    folder cannot be written. ``flags``: the compiler's options (part of the cache key;
    default CFLAGS). The record beside the library names what it is (the source's SHA-256,
    ``name``, the ``functions`` it exports), checked before it is loaded."""
    flags = CFLAGS if flags is None else flags
    cmd_id = " ".join((os.path.basename(compiler),) + tuple(flags))
    base = cache_dir() if base is None else base
    target = base / _cache_key(code, compiler, flags) / f"{name}.so"
    identity = dict(source_sha256=_sha256(code), name=name, functions=sorted(functions))
    if cached_library_ok(target, **identity):
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with _locked(target.parent):
        if cached_library_ok(target, **identity):   # another process built it meanwhile
            return target
        if target.exists():
            rec = _record(target)
            if "library" not in rec and cached_library_ok(target):
                why = None      # a record of an older version, without the identity: rebuilt
            elif cached_library_ok(target):
                why = (f"is not the library wanted: its record names the source "
                       f"{rec.get('source')} (SHA-256 {str(rec.get('source_sha256'))[:12]}...) "
                       f"and the library {rec.get('library')}, not {src.name} "
                       f"({identity['source_sha256'][:12]}...) and {name}")
            else:
                why = "does not match its recorded size and SHA-256 (truncated or damaged)"
            if why:
                warnings.warn(f"the cached library {target} {why}: rebuilding it",
                              CacheWarning, stacklevel=3)
        _announce(target.parent)
        fd, tmp = tempfile.mkstemp(suffix=".so.tmp", dir=target.parent)
        os.close(fd)
        try:
            cmd = [compiler, *flags, str(src), "-o", tmp, "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                said = (proc.stdout + proc.stderr).strip()
                err = CompileError(f"compiling {src.name} failed: {compiler} exited "
                                   f"{proc.returncode}{'' if said else ' with no output'}; "
                                   "check CC (or install gcc), or run with --backend "
                                   f"serialized (the command: {' '.join(cmd)})"
                                   + (f"; its output:\n{said}" if said else ""))
                err.output = said
                raise err
            data = pathlib.Path(tmp).read_bytes()
            if not _looks_like_library(data):
                raise CompileError(
                    f"compiling {src.name}: the compiler ({' '.join(cmd)}) exited 0 but wrote "
                    + ("no library (0 bytes)" if not data else
                       f"{len(data)} bytes that are not a shared library")
                    + f"; its output:\n{proc.stdout}{proc.stderr}\nCheck CC, or run with "
                    "--backend serialized")
            rec = {"bytes": len(data), "sha256": _sha256(data), "command": cmd_id,
                   "source": src.name, "source_sha256": _sha256(code), "library": name,
                   "functions": sorted(functions)}
            rtmp = _record_path(pathlib.Path(tmp))
            rtmp.write_text(json.dumps(rec, indent=1) + "\n")
            # library first, then its record: a reader that finds a record always finds the
            # library it describes (an older record with a new library fails the check and
            # waits for this lock)
            os.replace(tmp, target)
            os.replace(rtmp, _record_path(target))
        finally:
            for leftover in (tmp, tmp + ".json"):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(leftover)
    return target


def fallback_cache_dir() -> pathlib.Path:
    """A per-user temporary cache, used when the configured one cannot be written."""
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return pathlib.Path(tempfile.gettempdir()) / f"odin-cache-{uid}"


def compile_with_fallback(saturation: str, compiler: str, required: bool):
    """compile_library into the cache, else into a temporary cache, with a warning; returns
    the library path, or None (serialized functions) when neither can be written and the
    compiled backend is not ``required``."""
    first = cache_dir()
    try:
        return compile_library(saturation, compiler, first)
    except OSError as e:
        reason = f"{e.strerror or e}{': ' + str(e.filename) if e.filename else ''}"
    second = fallback_cache_dir()
    warnings.warn(f"the cache folder {first} cannot be used ({reason}): compiling into "
                  f"{second} instead (set ODIN_CACHE to choose another)", CacheWarning,
                  stacklevel=3)
    try:
        return compile_library(saturation, compiler, second)
    except OSError as e:
        msg = (f"no writable cache folder ({first}: {reason}; {second}: {e.strerror or e})")
    if required:
        raise CompileError(msg + "; set ODIN_CACHE to a writable folder")
    warnings.warn(msg + ": using the serialized CasADi functions, which run slower",
                  CacheWarning, stacklevel=3)
    return None


class Library:
    """The generated functions of one saturation function, compiled or serialized."""

    def __init__(self, saturation: str = None, backend: str = "auto"):
        m = manifest()
        saturation = saturation or m["default_saturation"]
        if saturation not in m["saturations"]:
            raise NotGeneratedError(f"solver.saturation {saturation!r} is not generated; "
                                    f"choose one of {sorted(m['saturations'])}")
        if backend not in ("auto", "compiled", "serialized"):
            raise NotGeneratedError(f"backend must be 'auto', 'compiled' or 'serialized': "
                                    f"{backend!r}")
        self.saturation = saturation
        self.entry = m["saturations"][saturation]
        self.path = None
        # why the serialized functions run though they were not asked for (None: asked for,
        # or compiled)
        self.why_serialized = None
        if backend in ("auto", "compiled"):
            compiler = find_compiler()
            if compiler is None:
                if backend == "compiled":
                    raise CompileError("no C compiler found (set CC or install cc/gcc)")
                warnings.warn("no C compiler found (set CC or install gcc): using the "
                              "serialized CasADi functions, which run slower, and CVODES for "
                              "every loop (the C integrators need the compiler too); the "
                              "numbers agree with a compiled run to the tolerances, not bit "
                              "for bit", CompilerMissingWarning, stacklevel=2)
                backend = "serialized"
                self.why_serialized = "no C compiler was found"
            else:
                self.path = compile_with_fallback(saturation, compiler, backend == "compiled")
                backend = "compiled" if self.path is not None else "serialized"
                if self.path is None:
                    self.why_serialized = "no writable cache folder for the compiled code"
        if backend == "serialized" and ca.__version__ != m["casadi"]:
            backend = self._instead_of_serialized(saturation, m["casadi"])
        self.backend = backend
        self._cache = {}

    def _instead_of_serialized(self, saturation, wrote):
        """CasADi's serialization format is its version's: the serialized functions are read
        only by the CasADi that wrote them (manifest "casadi"). With another, the generated C
        (which any CasADi 3 loads) is compiled and used instead, with a one-line warning."""
        have = ca.__version__
        compiler = find_compiler()
        if compiler is None:
            raise CompileError(f"the serialized CasADi functions need CasADi {wrote} (installed: "
                               f"{have}) and no C compiler was found for the compiled code: "
                               f"install a C compiler (or set CC), or pip install casadi=={wrote}")
        self.path = compile_with_fallback(saturation, compiler, True)
        warnings.warn(f"the serialized CasADi functions need CasADi {wrote}, installed is {have}: "
                      "using the compiled code instead", CasadiVersionWarning, stacklevel=3)
        return "compiled"

    def function(self, name: str) -> ca.Function:
        if name not in self._cache:
            if name not in self.entry["functions"]:
                raise KeyError(f"no generated function {name!r}; have "
                               f"{sorted(self.entry['functions'])}")
            if self.backend == "compiled":
                f = ca.external(name, str(self.path))
            else:
                info = self.entry["functions"][name]
                text = verified_bytes(generated_dir() / self.saturation / info["serialized"],
                                      info.get("serialized_sha256")).decode()
                body = "".join(l for l in text.splitlines() if not l.startswith("#"))
                f = ca.Function.deserialize(body)
            self._cache[name] = f
        return self._cache[name]

    def names(self, function: str, io: str, arg: str):
        """Ordered element names of input or output ``arg`` of ``function``: a new list (a
        caller that sorts or extends it, a Result's state_names, leaves the library's alone)."""
        for n, elements in self.entry["functions"][function][io]:
            if n == arg:
                return list(elements)
        raise KeyError(f"{function} has no {io[:-1]} {arg!r}")


@functools.lru_cache(maxsize=None)
def library(saturation: str = None, backend: str = "auto") -> Library:
    return Library(saturation, backend)


def library_for(saturation: str, lib: Library = None, backend: str = "auto") -> Library:
    """``lib`` when given (its saturation must be the scenario's ``saturation``: a library of
    another one would run another controller, silently), else library(saturation, backend)."""
    if lib is None:
        return library(saturation, backend)
    if lib.saturation != saturation:
        raise errors.InputError(f"lib is the library of saturation {lib.saturation!r}, the "
                                f"scenario's solver.saturation is {saturation!r}: give "
                                f"loader.library({saturation!r}) or set solver.saturation")
    return lib
