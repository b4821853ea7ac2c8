"""Writing a run: NPZ and CSV time series and a JSON metadata record, set in place atomically.

Columns (CSV) and arrays (NPZ) are named in README.md, section "Output files".

Every command writes its results through ``OutputSet``: the files go into a temporary folder
next to the output folder, and only when every one of them is complete are they moved into
place (os.replace, metadata.json last, the previous set's metadata removed first, so a folder
with a metadata.json always holds one complete set). A result marked incomplete never replaces
a complete one: it goes to ``<out>.incomplete`` instead. The folder is checked for
writability before any work.
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import pathlib
import platform
import shutil
import tempfile

import casadi as ca
import numpy as np

from . import __version__, errors, loader

METADATA = "metadata.json"


def check_writable(target, option="--out") -> pathlib.Path:
    """Raise errors.InputError naming ``option`` unless ``target`` can receive an output set:
    it is a folder or does not exist yet, and a temporary folder can be made beside it."""
    target = pathlib.Path(target)
    if target.exists() and not target.is_dir():
        raise errors.InputError(f"{option} {target}: exists and is not a folder; choose a "
                                "folder")
    full = pathlib.Path(os.path.abspath(target))     # "." and ".." have a real name here
    parent = full.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        probe = tempfile.mkdtemp(prefix=f".{full.name}.probe-", dir=parent)
        os.rmdir(probe)
    except OSError as e:
        raise errors.InputError(f"{option} {target}: cannot write beside it in {parent} "
                                f"({e.strerror or e}); choose a writable folder") from None
    if target.is_dir() and not os.access(target, os.W_OK | os.X_OK):
        raise errors.InputError(f"{option} {target}: the folder is not writable; choose "
                                "another one")
    return target


def check_file_writable(path, option="--out") -> pathlib.Path:
    """Raise errors.InputError naming ``option`` unless the file ``path`` can be written in
    place (atomically, by write_text_atomic): not a folder, and its folder writable."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise errors.InputError(f"{option} {path}: is a folder; give a file name")
    parent = path.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.probe-", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise errors.InputError(f"{option} {path}: cannot write in {parent} "
                                f"({e.strerror or e}); choose a writable place") from None
    return path


def write_text_atomic(path, text):
    """Write ``text`` to a temporary file beside ``path``, then move it into place: a reader
    sees the old file or the whole new one, never a truncated one."""
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp-", dir=path.absolute().parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def _previous(target):
    """The metadata of the set now in ``target`` (None when there is none or it is unreadable)."""
    try:
        return json.loads((target / METADATA).read_text())
    except (OSError, ValueError):
        return None


def _digest(path):
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _owner():
    """host.pid of this process, in a staging folder's name: a later run can tell a folder
    whose writer is gone (SIGKILL, a power cut) from one still being written."""
    host = "".join(c if c.isalnum() else "_" for c in platform.node())[:40] or "host"
    return f"{host}.{os.getpid()}"


def remove_dead_staging(full: pathlib.Path):
    """Remove the staging folders of ``full`` left by a process of this host that no longer
    exists (killed before it could clean up). Folders of live processes, of other hosts and
    of the older naming without an owner are left alone."""
    host = _owner().rsplit(".", 1)[0]
    prefix = f".{full.name}.tmp-{host}."
    try:
        entries = list(full.parent.iterdir())
    except OSError:
        return
    for d in entries:
        if not d.name.startswith(prefix):
            continue
        pid = d.name[len(prefix):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
            continue                    # alive (or not ours to signal): leave it
        except ProcessLookupError:
            pass
        except OSError:
            continue
        shutil.rmtree(d, ignore_errors=True)


class OutputSet:
    """An output set written into a temporary folder next to ``target`` and moved into place
    by ``commit``::

        with output.OutputSet(args.out) as o:      # checks --out before any work
            result = simulate(...)
            write(result, o.dir, ...)              # any files into o.dir
            final = o.commit(meta, complete=True, requested={...}, completed={...})

    ``owns`` names every file a set of this command may hold; those the new set does not
    write are removed, so no stale figure stays beside new data (other files are left). An
    exception inside the block leaves ``target`` untouched."""

    def __init__(self, target, option="--out", owns=()):
        self.target = pathlib.Path(target)
        self.option = option
        self.owns = set(owns)
        self.dir = None
        self.final = None

    def __enter__(self):
        check_writable(self.target, self.option)
        full = pathlib.Path(os.path.abspath(self.target))
        remove_dead_staging(full)
        self.dir = pathlib.Path(tempfile.mkdtemp(prefix=f".{full.name}.tmp-{_owner()}-",
                                                 dir=full.parent))
        return self

    def __exit__(self, exc_type, exc, tb):
        if self.dir is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
        if exc is None or self.final is not None:
            return False
        unchanged = self._unchanged()
        if isinstance(exc, errors.Interrupted):
            return False
        if isinstance(exc, KeyboardInterrupt):
            raise errors.Interrupted(f"nothing was written; {unchanged}") from None
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EIO,
                                                      errno.EROFS, errno.EACCES, errno.EFBIG):
            advice = errors.DISK_ADVICE.get(exc.errno)
            raise errors.RunError(f"writing the results failed: {exc.strerror or exc}"
                                  f"{' (' + str(exc.filename) + ')' if exc.filename else ''}; "
                                  f"{advice + '; ' if advice else ''}"
                                  f"nothing was replaced: {unchanged}") from exc
        return False

    def _unchanged(self):
        if _previous(self.target) is not None:
            return f"the previous results in {self.target} are unchanged"
        return f"{self.target} is unchanged"

    def commit(self, meta: dict, complete: bool = True, requested=None, completed=None):
        """Write ``meta`` (plus completeness, requested and completed work and every file's
        size and SHA-256) as metadata.json and move the set into place. Returns the folder it
        went to: ``target``, or ``<target>.incomplete`` when an incomplete set would
        otherwise replace a complete one."""
        files = sorted(p.name for p in self.dir.iterdir() if p.is_file() and p.name != METADATA)
        meta = dict(meta, complete=bool(complete), requested=requested, completed=completed,
                    files={n: {"bytes": (self.dir / n).stat().st_size,
                               "sha256": _digest(self.dir / n)} for n in files})
        with open(self.dir / METADATA, "w") as fh:
            fh.write(json.dumps(meta, indent=1) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        dest = self.target
        prev = _previous(dest)
        if not complete and prev is not None and prev.get("complete"):
            full = pathlib.Path(os.path.abspath(dest))
            dest = full.with_name(full.name + ".incomplete")
        dest.mkdir(parents=True, exist_ok=True)
        stale = self.owns     # only this command's own names: other files in the folder stay
        try:
            with errors.deferred_sigint():     # a Ctrl-C now waits for the last rename
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(dest / METADATA)   # from here on the folder claims no set
                for n in files:
                    os.replace(self.dir / n, dest / n)
                for n in stale - set(files) - {METADATA}:
                    with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                        os.unlink(dest / n)
                os.replace(self.dir / METADATA, dest / METADATA)
                self.final = dest
        except KeyboardInterrupt:
            raise errors.Interrupted(f"the results had been written completely to {dest}"
                                     + ("" if complete else " (marked incomplete)")) from None
        return dest



def columns(result):
    """Ordered (name, 1-D array) pairs: t, every closed-loop state, every diagnostic element."""
    cols = [("t", result.t)]
    cols += [(n, result.x[:, i]) for i, n in enumerate(result.state_names)]
    seen = {n for n, _ in cols}
    for out, arr in result.diag.items():
        for i, n in enumerate(result.diag_names[out]):
            if n in seen:  # diagnostics repeat no state name today; keep names unique anyway
                n = f"{out}.{n}"
            seen.add(n)
            cols.append((n, arr[:, i]))
    return cols


def metadata(result, wall_time=None, lib=None):
    """The provenance record of a run: versions, generated/ hash, backend, parameters."""
    m = loader.manifest()
    return {
        "odin": __version__, "casadi": ca.__version__, "numpy": np.__version__,
        "python": platform.python_version(), "generated_sha256": loader.generated_hash(),
        "generated_with": {"sympy": m["sympy"], "casadi": m["casadi"]},
        "backend": lib.backend if lib else None, "complete": result.complete,
        "integrator_stats": result.stats, "wall_time_s": wall_time,
        "scenario": result.scenario.as_dict(),
    }


SIM_FILES = ("timeseries.npz", "timeseries.csv", METADATA, "fig2.png", "fig2.pdf")


def run_progress(result):
    """(requested, completed) work of a simulated run, for the metadata."""
    so = result.scenario.solver
    t_end = float(result.t[-1]) if len(result.t) else 0.0
    return ({"t_final_s": so.t_final, "dt_s": so.dt},
            {"t_end_s": t_end, "samples": int(len(result.t))})


def write_files(result, outdir):
    """Write timeseries.npz and timeseries.csv into outdir (a staging folder); return paths."""
    outdir = pathlib.Path(outdir)
    cols = columns(result)
    npz = outdir / "timeseries.npz"
    arrays = {n: a for n, a in cols}
    arrays["state"] = result.x
    arrays["state_names"] = np.array(result.state_names)
    np.savez(npz, **arrays)
    csv = outdir / "timeseries.csv"
    np.savetxt(csv, np.column_stack([a for _, a in cols]), delimiter=",",
               header=",".join(n for n, _ in cols), comments="", fmt="%.12g")
    return [npz, csv]


def write(result, outdir, wall_time=None, lib=None, figure=None):
    """Write timeseries.npz, timeseries.csv, metadata.json (and fig2.png/.pdf when ``figure``
    is a matplotlib figure) as one output set into outdir; return the final paths."""
    with OutputSet(outdir, owns=SIM_FILES) as o:
        names = [p.name for p in write_files(result, o.dir)]
        if figure is not None:
            from . import plots
            names += [pathlib.Path(p).name for p in plots.save(figure, o.dir / "fig2")]
        requested, completed = run_progress(result)
        final = o.commit(metadata(result, wall_time, lib), result.complete, requested,
                         completed)
    return [final / n for n in names + [METADATA]]
