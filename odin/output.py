"""Writing a run: NPZ and CSV time series and a JSON metadata record, set in place atomically.

Columns (CSV) and arrays (NPZ) are named in docs/usage.md, section "Output files".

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
import warnings

import casadi as ca
import numpy as np

from . import __version__, core, errors, loader, params

METADATA = "metadata.json"


def _not_a_folder(path):
    """Why a folder cannot be made at or below ``path`` because of what already exists on
    the way (as written: 'a/../b' passes through 'a'): 'X is a file, not a folder' or 'X is
    a broken link (to T)', or 'the folder X cannot be entered (Permission denied)'; None when
    nothing stands in the way."""
    full = pathlib.Path(path).absolute()        # '..' kept: the system walks through a
    parts = full.parts
    for i in range(1, len(parts) + 1):
        p = pathlib.Path(*parts[:i])
        try:
            if p.is_dir():
                continue
            if p.is_symlink():
                return f"{p} is a broken link (to {os.readlink(p)})"
            if p.exists():
                return f"{p} is a file, not a folder"
        except OSError as e:                    # a folder on the way the user cannot search
            return f"the folder {p.parent} cannot be entered ({e.strerror or e})"
        return None                             # from here on everything is made new
    return None


def _blocked(folder, verb, e):
    """'cannot <verb> in FOLDER (why)', or, when FOLDER does not exist yet, 'cannot make the
    folder FOLDER in F (why)' with F the deepest folder on the way that exists."""
    here = next((p for p in (folder, *folder.parents) if _is_dir(p)), pathlib.Path(folder.anchor))
    where = f"cannot {verb} in {folder}" if here == folder else \
        f"cannot make the folder {folder} in {here}"
    return f"{where} ({e.strerror or e})"


def _is_dir(p):
    try:
        return p.is_dir()
    except OSError:
        return False


def check_writable(target, option="--out", advice=None) -> pathlib.Path:
    """Raise errors.InputError naming ``option`` unless ``target`` can receive an output set:
    it is a folder or does not exist yet, and a temporary folder can be made beside it.
    ``advice``: what to do, in place of choosing another folder (--resume, whose folder is the
    set's own)."""
    errors.check_path(target, option)
    target = pathlib.Path(target)

    def refuse(what, instead):
        return errors.InputError(f"{option} {target}: {what}; {advice or instead}")
    try:
        a_file = target.exists() and not target.is_dir()
    except OSError:           # a folder on the way cannot be entered: _not_a_folder names it
        a_file = False
    if a_file:
        raise refuse("exists and is not a folder", "choose a folder")
    full = pathlib.Path(os.path.abspath(target))     # "." and ".." have a real name here
    parent = full.parent
    why = _not_a_folder(target)
    if why is not None:
        raise refuse(why, "choose another path")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        probe = tempfile.mkdtemp(prefix=f".{full.name}.probe-", dir=parent)
        os.rmdir(probe)
    except OSError as e:
        raise refuse(_blocked(parent, "write beside it", e), "choose a writable folder") \
            from None
    if target.is_dir() and not os.access(target, os.W_OK | os.X_OK):
        raise refuse("the folder is not writable", "choose another one")
    return target


def check_file_writable(path, option="--out") -> pathlib.Path:
    """Raise errors.InputError naming ``option`` unless the file ``path`` can be written in
    place (atomically, by write_text_atomic): not a folder, and its folder writable."""
    errors.check_path(path, option)
    path = pathlib.Path(path)
    try:
        a_folder = path.is_dir()
    except OSError:           # a folder on the way cannot be entered: _not_a_folder names it
        a_folder = False
    if a_folder:
        raise errors.InputError(f"{option} {path}: is a folder; give a file name")
    parent = path.absolute().parent
    why = _not_a_folder(pathlib.Path(path).parent)
    if why is not None:
        raise errors.InputError(f"{option} {path}: {why}; choose another path")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.probe-", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise errors.InputError(f"{option} {path}: {_blocked(parent, 'write', e)}; choose a "
                                "writable place") from None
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


class MixedFolderWarning(UserWarning):
    """An output set written into a folder that keeps files of an earlier set of another
    command (its metadata.json no longer lists them)."""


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
        errors.check_path(target, option)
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
                                  f"nothing was replaced: {unchanged}; the results of this "
                                  "run could not be kept: run it again once they can be "
                                  "written") from exc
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
        for n in files:     # on disk before metadata.json vouches for them (a power cut)
            fd = os.open(self.dir / n, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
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
        # files of the set written there before that this command does not write (another
        # command's results): left in place, but no metadata.json vouches for them any more
        before = prev.get("files") if isinstance(prev, dict) else None
        left = sorted(n for n in before if isinstance(n, str) and n not in files
                      and n not in stale and (dest / n).is_file()) \
            if isinstance(before, dict) and dest == self.target else []
        if left:
            warnings.warn(f"{dest} also holds {', '.join(left)} of the results written there "
                          f"before ({prev.get('command', 'another command')}); its "
                          "metadata.json now describes this command's results only: give each "
                          "command its own folder", MixedFolderWarning)
        return dest



# The columns the runtime adds to the generated functions' elements (whose units and meanings
# generated/manifest.json records): name -> (unit, or the manifest element whose unit it has;
# description). The sampled-data loop's controls: what the controller commanded (held over
# the period) and what the plant received after the actuators' magnitude limit, rate limit and lag.
RUNTIME_COLUMNS = {
    "tau_u_cmd": ("tau_u", "surge force commanded by the controller at the sample, held over "
                           "the period (NaN at the last sample)"),
    "tau_r_cmd": ("tau_r", "yaw moment commanded by the controller at the sample, held over "
                           "the period (NaN at the last sample)"),
    "tau_u_plant": ("tau_u", "surge force the plant receives (after the magnitude limit, rate limit and "
                             "thruster lag)"),
    "tau_r_plant": ("tau_r", "yaw moment the plant receives (after the magnitude limit, rate limit and "
                             "thruster lag)"),
    "at_limit_u": ("1", "1 when the surge command of the period from this sample is at the "
                        "magnitude or rate limit, else 0"),
    "at_limit_r": ("1", "1 when the yaw command of the period from this sample is at the "
                        "magnitude or rate limit, else 0"),
    "tau_Eu_true": ("tau_Eu", "the true load at the sample, earth-fixed x (what tau_hat_Eu "
                              "estimates)"),
    "tau_Ev_true": ("tau_Ev", "the true load at the sample, earth-fixed y (what tau_hat_Ev "
                              "estimates)"),
    "tau_Er_true": ("tau_Er", "the true load moment at the sample (what tau_hat_Er estimates)"),
}

# The columns of a Monte Carlo summary (odin.montecarlo.COLUMNS) that are not elements of the
# manifest (x0, ..., tau_Eu, ..., k11, ... are): (unit or manifest element, description).
# "nominal": a maximum over quantities of different units (metres and radians, forces and
# moments), read in each one's own unit.
SUMMARY_COLUMNS = {
    "run": ("1", "index of the run in the sweep (its draws are a function of --seed and it)"),
    "converged": ("1", "1 when every tracking error stays below the tolerance until the end "
                       "(the tracking claim), else 0"),
    "t_settle": ("s", "time from which every tracking error stays below the tolerance"),
    "final_max_error": ("nominal", "largest |tracking error| at the end (m, m/s, rad, rad/s "
                                   "each in its own unit)"),
    "max_bound_excursion": ("nominal", "largest excursion of an estimate outside its bounds "
                                       "(N or N m)"),
    "peak_tau_u": ("tau_u", "peak |tau_u| at the plant input (after the actuator limits)"),
    "peak_tau_r": ("tau_r", "peak |tau_r| at the plant input (after the actuator limits)"),
    "rms_position": ("m", "RMS position error over the second half of the run"),
    "rms_heading": ("rad", "RMS heading error over the second half of the run"),
    "time_at_limit": ("1", "fraction of the samples at an actuator limit"),
    "max_load_excursion": ("nominal", "largest excursion of the true load outside the bounds "
                                      "(8) (N or N m)"),
    "max_estimate_error": ("nominal", "largest |tau_hat - tau_E| over the second half (N or "
                                      "N m)"),
    "status": ("1", "the integrator's status of the run: ok, or why it failed (not whether "
                    "it converged: see converged)"),
}

# The columns of the tables of odin lyapunov (lyapunov.csv) and odin certificate
# (certificate.csv): (unit or manifest element, description). "nominal": the units of the
# Hessian H of V4' (W per squared unit of each error pair).
TABLE_COLUMNS = {
    "segment": ("1", "steady state of the Section 6 reference: line or circle"),
    "case": ("1", "tau~ = 0: estimates at the true loads; tau~ != 0: estimates inside (8)"),
    "n": ("1", "points sampled"),
    "scale": ("1", "factor on every sampled error"),
    "fraction_negative": ("1", "fraction of the points with V4' < 0"),
    "max_V4_dot": ("V4_dot", "largest V4' over the points"),
    "median_X1e_norm_where_fails": ("m", "median ||X1e|| of the points with V4' >= 0"),
    "median_abs_psi_e_where_fails": ("psi_e", "median |psi_e| of the points with V4' >= 0"),
    "preset": ("1", "the preset or scenario file"),
    "feedback": ("1", "output or state feedback"),
    "margin_t": ("nominal", "the SDP's largest margin t: H(rho, phi_k) + t I <= 0 at the "
                            "sampled phases (units of H)"),
    "lmax_numpy": ("nominal", "largest eigenvalue of H at the SDP's rho (NumPy; units of H)"),
    "lmax_mpmath": ("nominal", "largest eigenvalue of H at the SDP's rho (mpmath, 50 digits)"),
    "gamma_sampled": ("1/s", "decay rate of V4 at the SDP's rho, at the sampled phases"),
    "gamma_all": ("1/s", "decay rate of V4 at the SDP's rho, bounded over every phase"),
    "H3_re_re": ("nominal", "H3[r_e, r_e] = 2 (J k3 - d_r - beta_r1 k4)"),
    "answer": ("1", "the verdict: no rho (with the exact dual certificate) or feasible"),
}

# Units of the departure tables (odin.params: Sensors, Actuators, Sea, ModelError), for the
# drawn columns of a Monte Carlo summary and the active departures of a run
DEPARTURE_UNITS = {
    "sensors": dict(sigma_x="m", sigma_y="m", sigma_psi="rad", sigma_u="m/s", sigma_v="m/s",
                    sigma_r="rad/s", bias_x="m", bias_y="m", bias_psi="rad",
                    drift_sigma_x="m", drift_sigma_y="m", drift_sigma_psi="rad",
                    drift_tau="s", seed="1"),
    "actuators": dict(tau_u_max="N", tau_r_max="N m", rate_u_max="N/s", rate_r_max="N m/s",
                      lag="s"),
    "sea": dict(Hs="m", Tp="s", spectrum="1", gamma="1", components="1", wave_gain_x="N/m",
                wave_gain_y="N/m", wave_gain_n="N m/m", current_sigma="m/s",
                current_mu="1/s", current_min="m/s", current_max="m/s",
                direction_sigma="rad", direction_mu="1/s", direction_max="rad",
                gust_sigma_x="N", gust_sigma_y="N", gust_sigma_n="N m", gust_tau="s",
                seed="1"),
    "model_error": dict(m_RB="1", m_A="1", J="1", d_l="1", d_r="1"),
}


def describe(name):
    """(unit, description) of a time-series column or summary quantity ``name``: the
    manifest's element (a diagnostic repeated under ``output.name`` is the element ``name``),
    a runtime column, or a departure ``group.key``. KeyError for an unknown name."""
    elements = loader.manifest()["elements"]
    group, _, key = name.rpartition(".")
    if group in DEPARTURE_UNITS and key in DEPARTURE_UNITS[group]:
        return DEPARTURE_UNITS[group][key], f"departure {name}"
    for table in (RUNTIME_COLUMNS, SUMMARY_COLUMNS, TABLE_COLUMNS):
        if name in table:
            unit, text = table[name]
            return (elements[unit][0] if unit in elements else unit), text
    unit, text = elements[key]
    return unit, text


def column_info(names):
    """{name: {"unit", "long_name"}} for metadata.json and the units sidecar."""
    info = {}
    for n in names:
        unit, text = describe(n)
        info[n] = {"unit": unit, "long_name": text}
    return info


def columns(result):
    """Ordered (name, 1-D array) pairs: t, every closed-loop state, every diagnostic element,
    and for a sampled-data run the commanded and applied controls (RUNTIME_COLUMNS)."""
    cols = [("t", result.t)]
    cols += [(n, result.x[:, i]) for i, n in enumerate(result.state_names)]
    seen = {n for n, _ in cols}
    for out, arr in result.diag.items():
        for i, n in enumerate(result.diag_names[out]):
            if n in seen:  # diagnostics repeat no state name today; keep names unique anyway
                n = f"{out}.{n}"
            seen.add(n)
            cols.append((n, arr[:, i]))
    return cols + plant_input_columns(result)


def plant_input_columns(result):
    """The sampled-data loop's controls at the samples: commanded (held) and at the plant,
    the samples at an actuator limit and the true loads (what a run with departures has)."""
    held = getattr(result, "tau_held", None)
    if held is None:
        return []
    cmd = getattr(result, "tau_cmd", None)
    applied = getattr(result, "plant_input", None)
    cmd = held if cmd is None else cmd            # no actuator model: the plant gets the command
    applied = held if applied is None else applied
    cols = [("tau_u_cmd", cmd[:, 0]), ("tau_r_cmd", cmd[:, 1]),
            ("tau_u_plant", applied[:, 0]), ("tau_r_plant", applied[:, 1])]
    at = getattr(result, "at_limit", None)
    if at is not None:
        cols += [("at_limit_u", at[:, 0].astype(float)), ("at_limit_r", at[:, 1].astype(float))]
    loads = getattr(result, "loads", None)
    if loads is not None:
        cols += [(n, loads[:, i]) for i, n in enumerate(("tau_Eu_true", "tau_Ev_true",
                                                        "tau_Er_true"))]
    return cols


FORMATS = ("csv", "netcdf")   # --format: the time series as NPZ + CSV (+ units), or netCDF
UNITS_SUFFIX = ".units.csv"    # the CSV's sidecar: name,unit,long_name, one row per column


def check_format(fmt, option="--format"):
    """Raise errors.InputError (before any work) unless ``fmt`` can be written here:
    netcdf needs xarray and a netCDF engine (the 'netcdf' extra)."""
    if fmt not in FORMATS:
        raise errors.InputError(f"{option} {fmt!r}: choose one of {', '.join(FORMATS)}")
    if fmt == "netcdf":
        netcdf_engine(f"{option} netcdf")
    return fmt


def netcdf_engine(option="--format netcdf"):
    """The netCDF engine xarray writes with: netCDF4 (the reference library), else
    h5netcdf; an InputError naming the extra when neither (or xarray) is installed."""
    import importlib.util
    if importlib.util.find_spec("xarray") is not None:
        for module, engine in (("netCDF4", "netcdf4"), ("h5netcdf", "h5netcdf")):
            if importlib.util.find_spec(module) is not None:
                return engine
    raise errors.InputError(f"{option} needs xarray and netCDF4 (the 'netcdf' extra): "
                            + errors.install_extra("netcdf"))


def _attr(v):
    """A value as a netCDF attribute: numbers and strings as they are, the rest as JSON."""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, (int, float, str)) and not isinstance(v, bool):
        return v
    return json.dumps(v, default=str)


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = _attr(v)
    return out


def write_netcdf(path, dim, cols, global_attrs):
    """Write ``cols`` ((name, 1-D array), the first the coordinate ``dim``) as a netCDF file
    with CF-style attributes: units and long_name on every variable (from ``describe``), the
    global attributes ``global_attrs`` (flattened: "scenario.gains.k11" and so on)."""
    import xarray as xr
    info = {n: {"units": i["unit"], "long_name": i["long_name"]}     # CF's attribute names
            for n, i in column_info([n for n, _ in cols]).items()}
    (coord, values), rest = cols[0], cols[1:]
    assert coord == dim, (coord, dim)
    data = {n: ((dim,), np.asarray(a), info[n]) for n, a in rest}
    coords = {dim: ((dim,), np.asarray(values), dict(info[coord]))}
    if dim == "t":
        coords[dim][2].update(axis="T")
    ds = xr.Dataset(data, coords=coords,
                    attrs={"Conventions": "CF-1.10", **_flat(global_attrs)})
    ds.to_netcdf(path, engine=netcdf_engine())
    return path


def units_text(names):
    """A CSV's units sidecar: name,unit,long_name, one row per column of the CSV."""
    import csv
    import io
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(("name", "unit", "long_name"))
    for n, i in column_info(names).items():
        w.writerow((n, i["unit"], i["long_name"]))
    return buf.getvalue()


def write_units(path, names):
    """Write the units sidecar of a CSV with columns ``names`` (units_text) to ``path``."""
    pathlib.Path(path).write_text(units_text(names))
    return path


def csv_to_netcdf(csv_path, nc_path, dim, global_attrs):
    """A table written as CSV (a Monte Carlo summary: first column ``dim``) as netCDF with
    CF-style attributes: numbers as float64, True/False as 1/0, text as strings."""
    import csv
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
        names = list(rows[0]) if rows else next(csv.reader(open(csv_path)))

    def column(n):
        vals = [r[n] for r in rows]
        if all(v in ("True", "False") for v in vals) and vals:
            return np.array([v == "True" for v in vals], dtype=np.int8)
        try:
            return np.array([float(v) for v in vals])
        except ValueError:
            return np.array(vals, dtype=object)

    cols = [(n, column(n)) for n in names]
    cols[0] = (dim, cols[0][1].astype(np.int64) if cols[0][1].dtype.kind == "f" else cols[0][1])
    return write_netcdf(nc_path, dim, cols, global_attrs)


def netcdf_attrs(result, title=None, command=None):
    """The global attributes of a run's netCDF file: the scenario, the departures, the
    provenance."""
    m = loader.manifest()
    attrs = {"title": title or "ODIN closed-loop simulation",
             "source": f"odin {__version__} (CasADi {ca.__version__}), generated/ "
                       f"{loader.generated_hash()[:12]}",
             "feedback": result.scenario.solver.feedback,
             "complete": int(bool(result.complete)),
             "departures": json.dumps(params.departure_values(result.scenario)),
             "generated_with": json.dumps({"sympy": m["sympy"], "casadi": m["casadi"]}),
             "scenario": result.scenario.as_dict()}
    if command:
        attrs["history"] = command
    return attrs


def metadata(result, wall_time=None, lib=None):
    """The provenance record of a run: versions, generated/ hash, backend, parameters, the
    unit and meaning of every column, the active departures and the time at each limit."""
    m = loader.manifest()
    limits = {k: result.stats[k] for k in ("time_at_limit_u", "time_at_limit_r")
              if k in result.stats}
    return {
        "columns": column_info([n for n, _ in columns(result)]),
        "departures": params.departure_values(result.scenario),
        **({"time_at_limit": limits} if limits else {}),
        "odin": __version__, "casadi": ca.__version__, "numpy": np.__version__,
        "python": platform.python_version(), "generated_sha256": loader.generated_hash(),
        "generated_with": {"sympy": m["sympy"], "casadi": m["casadi"]},
        "backend": lib.backend if lib else None, "complete": result.complete,
        "integrator_stats": result.stats, "wall_time_s": wall_time,
        "scenario": result.scenario.as_dict(),
    }


SIM_FILES = ("timeseries.npz", "timeseries.csv", "timeseries" + UNITS_SUFFIX, "timeseries.nc",
             METADATA, "fig2.png", "fig2.pdf")


def run_progress(result):
    """(requested, completed) work of a simulated run, for the metadata."""
    so = result.scenario.solver
    t_end = float(result.t[-1]) if len(result.t) else 0.0
    return ({"t_final_s": so.t_final, "dt_s": so.dt},
            {"t_end_s": t_end, "samples": int(len(result.t))})


def write_files(result, outdir, fmt="csv", command=None):
    """Write the time series into outdir (a staging folder): timeseries.npz, timeseries.csv
    and its units sidecar timeseries.units.csv (``fmt`` csv), or timeseries.nc (netcdf, with
    CF-style attributes and ``command`` as its history); return the paths."""
    outdir = pathlib.Path(outdir)
    cols = columns(result)
    if fmt == "netcdf":
        return [write_netcdf(outdir / "timeseries.nc", "t", cols,
                             netcdf_attrs(result, command=command))]
    npz = outdir / "timeseries.npz"
    arrays = {n: a for n, a in cols}
    arrays["state"] = result.x
    arrays["state_names"] = np.array(result.state_names)
    np.savez(npz, **arrays)
    csv = outdir / "timeseries.csv"
    np.savetxt(csv, np.column_stack([a for _, a in cols]), delimiter=",",
               header=",".join(n for n, _ in cols), comments="", fmt="%.12g")
    units = write_units(outdir / ("timeseries" + UNITS_SUFFIX), [n for n, _ in cols])
    return [npz, csv, units]


def write(result, outdir, wall_time=None, lib=None, figure=None, fmt="csv"):
    """Write the time series (write_files, ``fmt`` csv or netcdf), metadata.json (and
    fig2.png/.pdf when ``figure`` is a matplotlib figure) as one output set into outdir;
    return the final paths."""
    check_format(fmt)
    if not isinstance(result, core.Result):
        raise errors.InputError(f"output.write: result must be an odin.core.Result (what "
                                f"core.simulate or sampled.run returns): got "
                                f"{type(result).__name__}")
    if figure is not None and not hasattr(figure, "savefig"):
        raise errors.InputError(f"output.write: figure must be a matplotlib figure (or None): "
                                f"got {type(figure).__name__}")
    with OutputSet(outdir, "output.write: outdir", owns=SIM_FILES) as o:
        names = [p.name for p in write_files(result, o.dir, fmt)]
        if figure is not None:
            from . import plots
            names += [pathlib.Path(p).name for p in plots.save(figure, o.dir / "fig2")]
        requested, completed = run_progress(result)
        final = o.commit(metadata(result, wall_time, lib), result.complete, requested,
                         completed)
    return [final / n for n in names + [METADATA]]
