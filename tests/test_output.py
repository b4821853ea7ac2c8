"""Units and descriptions in every output: the CSV's units sidecar, metadata.json's columns,
the netCDF files (--format netcdf) with CF-style attributes, the Monte Carlo summary; and the
plant input of the sampled-data loop (commanded, applied, at a limit) in the time series.

The units checked against come from generated/manifest.json, which the derivation writes
(derive/), not from the output code; the applied control is checked against the saturation
applied by hand to the commanded one."""
import csv
import errno
import json
import os
import pathlib
import re

import numpy as np
import pytest
from conftest import needs_extra

from odin import errors, loader, montecarlo, output, params, sampled, sim
from odin.commands import montecarlo as montecarlo_cmd
from odin.commands import sim as sim_cmd

NETCDF = needs_extra("netcdf", "xarray", "netCDF4")
ELEMENTS = loader.manifest()["elements"]
SIM = ["--preset", "fast", "--t-final", "4", "--dt", "0.05", "--no-plot"]
LIMITED = SIM + ["--sample-time", "0.05", "--departure", "actuators.tau_r_max=20"]


def _unit_expected(name):
    """The unit a column must have, from the manifest: the element itself, or for the
    runtime's columns the element of the same quantity (a control, a load) or 1 (a flag)."""
    base = name.rpartition(".")[2]
    if base in ELEMENTS:
        return ELEMENTS[base][0]
    same = {"tau_u_cmd": "tau_u", "tau_u_plant": "tau_u", "tau_r_cmd": "tau_r",
            "tau_r_plant": "tau_r", "tau_Eu_true": "tau_hat_Eu", "tau_Ev_true": "tau_hat_Ev",
            "tau_Er_true": "tau_hat_Er"}   # a load in the unit of its estimate
    if name in same:
        return ELEMENTS[same[name]][0]
    assert name.startswith("at_limit_"), name
    return "1"


def _sim(tmp_path, argv, name="o"):
    out = tmp_path / name
    assert sim_cmd.main(argv + ["--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("argv", [SIM, LIMITED], ids=["continuous", "sampled-limited"])
def test_every_column_has_its_unit_in_the_sidecar_and_metadata(tmp_path, capsys, argv):
    out = _sim(tmp_path, argv)
    header = next(csv.reader(open(out / "timeseries.csv")))
    side = list(csv.DictReader(open(out / "timeseries.units.csv")))
    assert [r["name"] for r in side] == header          # one row per column, in order
    cols = json.loads((out / "metadata.json").read_text())["columns"]
    assert list(cols) == header
    for r in side:
        want = _unit_expected(r["name"])
        assert r["unit"] == want == cols[r["name"]]["unit"], r
        assert r["long_name"] and cols[r["name"]]["long_name"] == r["long_name"]
    assert ("tau_r_plant" in header) == ("--sample-time" in argv)


def test_the_plant_input_is_the_saturated_command(tmp_path, capsys):
    """actuators.tau_r_max = 20 N m: the plant receives clip(command, -20, 20) at every
    sample, the flags mark the samples where |command| >= 20, their mean is the summary's
    and metadata's time at the limit, and the summary prints what the plant received beside
    the commanded peak."""
    out = _sim(tmp_path, LIMITED)
    text = capsys.readouterr().out
    d = np.load(out / "timeseries.npz")
    cmd, plant, at = d["tau_r_cmd"][:-1], d["tau_r_plant"][:-1], d["at_limit_r"][:-1]
    assert np.abs(cmd).max() > 20.0                  # the controller asks for more ...
    np.testing.assert_array_equal(plant, np.clip(cmd, -20.0, 20.0))   # ... the plant gets this
    np.testing.assert_array_equal(at, (np.abs(cmd) >= 20.0).astype(float))
    np.testing.assert_array_equal(d["tau_u_plant"][:-1], d["tau_u_cmd"][:-1])  # no surge limit
    assert np.isnan(d["tau_r_cmd"][-1])              # no period after the last sample
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["departures"] == {"actuators.tau_r_max": 20.0}
    assert meta["time_at_limit"]["time_at_limit_r"] == pytest.approx(at.mean(), abs=1e-12)
    peak = np.abs(cmd).max()
    assert f"peak |tau_r| commanded {peak:.6g} N m, at the plant 20 N m" in text, text
    assert f"at the limit {at.mean() * 100:.3g} % of the time" in text
    assert "departures: actuators.tau_r_max = 20" in text


def test_held_command_without_departures_is_the_control_law(tmp_path, capsys):
    """Without an actuator model the plant gets the held command, which at each sample is
    the control law tau* (the diagnostics' tau, evaluated separately) at that sample."""
    out = _sim(tmp_path, SIM + ["--sample-time", "0.05"])
    d = np.load(out / "timeseries.npz")
    for a in ("u", "r"):
        np.testing.assert_array_equal(d[f"tau_{a}_plant"], d[f"tau_{a}_cmd"])
        np.testing.assert_allclose(d[f"tau_{a}_cmd"][:-1], d[f"tau_{a}"][:-1], rtol=1e-12,
                                   atol=1e-9)
    assert "at_limit_u" not in d.files               # no limits: no flags


@NETCDF
def test_netcdf_opens_in_xarray_with_the_manifests_units(tmp_path, capsys):
    import xarray as xr
    nc = _sim(tmp_path, LIMITED + ["--format", "netcdf"], "nc")
    ref = _sim(tmp_path, LIMITED, "csv")
    assert sorted(p.name for p in nc.iterdir()) == ["metadata.json", "timeseries.nc"]
    d = np.load(ref / "timeseries.npz")
    with xr.open_dataset(nc / "timeseries.nc") as ds:
        assert ds.attrs["Conventions"].startswith("CF-")
        assert json.loads(ds.attrs["departures"]) == {"actuators.tau_r_max": 20.0}
        assert ds.attrs["scenario.actuators.tau_r_max"] == 20.0
        assert ds.attrs["scenario.gains.k21"] == 600.0          # the fast preset
        assert ds.attrs["history"].startswith("python -m odin.sim --preset fast")
        names = ["t"] + list(ds.data_vars)
        assert names == next(csv.reader(open(ref / "timeseries.csv")))
        for n in names:
            assert ds[n].attrs["units"] == _unit_expected(n), n
            assert ds[n].attrs["long_name"], n
            np.testing.assert_array_equal(ds[n].values, d[n], err_msg=n)   # the same numbers


@NETCDF
def test_monte_carlo_summary_units_and_netcdf(tmp_path, capsys):
    import xarray as xr
    out = tmp_path / "mc"
    argv = ["-n", "4", "--chunk", "2", "--t-final", "4", "--no-plot", "--no-progress",
            "--draw", "model_error.d_l=0.8:1.2", "--sample-time", "0.1", "--out", str(out),
            "--format", "netcdf"]
    assert montecarlo_cmd.main(argv) == 0
    rows = list(csv.DictReader(open(out / "summary.csv")))
    units = {r["name"]: r["unit"] for r in csv.DictReader(open(out / "summary.units.csv"))}
    assert list(units) == list(rows[0])
    # units by the quantity: the initial state as the state, loads as the estimates, gains
    # as the manifest's, the drawn model-error factor dimensionless
    for col, element in (("x0", "x"), ("psi0", "psi"), ("r0", "r"), ("tau_Er", "tau_hat_Er"),
                         ("tau_Eu", "tau_hat_Eu"),
                         ("k4", "k4"), ("peak_tau_r", "tau_r"), ("t_settle", "t")):
        assert units[col] == ELEMENTS[element][0], col
    assert units["model_error.d_l"] == "1"
    meta = json.loads((out / "metadata.json").read_text())
    assert {k: v["unit"] for k, v in meta["columns"].items()} == units
    with xr.open_dataset(out / "summary.nc") as ds:
        assert list(ds["run"].values) == [0, 1, 2, 3]
        for col in ("x0", "final_max_error", "model_error.d_l"):
            assert ds[col].attrs["units"] == units[col]
            np.testing.assert_array_equal(ds[col].values, [float(r[col]) for r in rows])
        assert list(ds["converged"].values) == [int(r["converged"] == "True") for r in rows]
        assert ds.attrs["seed"] == 0 and ds.attrs["runs"] == 4


def test_netcdf_without_its_extra_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "xarray" else real(name, *a))
    assert sim_cmd.main(SIM + ["--format", "netcdf", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--format netcdf needs xarray" in err
    assert "pip install -e '.[netcdf]'" in err
    assert not (tmp_path / "o").exists()


def test_every_departure_key_has_a_unit():
    import dataclasses
    classes = {"sensors": params.Sensors, "actuators": params.Actuators, "sea": params.Sea,
               "model_error": params.ModelError}
    assert sorted(output.DEPARTURE_UNITS) == sorted(classes)
    for group, table in output.DEPARTURE_UNITS.items():
        cls = classes[group]
        assert sorted(f.name for f in dataclasses.fields(cls)) == sorted(table), group
    with pytest.raises(KeyError):
        output.describe("no_such_column")
    # the runtime's own tables never shadow an element of the manifest (its unit wins)
    for table in (output.RUNTIME_COLUMNS, output.SUMMARY_COLUMNS, output.TABLE_COLUMNS):
        assert not set(table) & set(ELEMENTS), set(table) & set(ELEMENTS)


def test_figure_shows_what_the_plant_received():
    """Panel (h) of a sampled run with a yaw-moment limit: the plant's input (the clipped
    command) and the held command are both drawn, and the limit; the title names the
    departure."""
    from odin import plots
    s = params.fast(t_final=4.0, dt=0.05).replace(controller={"sample_time": 0.05},
                                                  actuators={"tau_r_max": 20.0})
    r = sampled.run(s)
    fig = plots.fig2(r, "t")
    axes = [a for a in fig.axes if a.get_ylabel() == "τᵣ (N m)"]
    assert len(axes) == 1
    lines = {ln.get_label(): ln for ln in axes[0].get_lines()}
    plant = lines["at the plant"].get_ydata()
    cmd = lines["commanded (held)"].get_ydata()
    assert np.nanmax(np.abs(cmd)) > 20.0 and np.nanmax(np.abs(plant)) == 20.0
    np.testing.assert_array_equal(plant[:-1], np.clip(cmd[:-1], -20.0, 20.0))
    assert sorted(lines["magnitude limit"].get_ydata()) == [20.0, 20.0]
    assert "departures: actuators.tau_r_max = 20" in fig._suptitle.get_text()


def test_lyapunov_and_certificate_tables_have_units(tmp_path, capsys):
    """lyapunov.csv's sidecar names every column; V4' in the manifest's unit of V4_dot, the
    failing points' |X1e| and |psi_e| in those of X1e1 and psi_e. certificate.csv's columns
    (written only with the sdp extra) are described too: rho in the manifest's units."""
    from odin import certificate, cli
    out = tmp_path / "l"
    assert cli.main(["lyapunov", "-n", "10", "--scales", "1", "--t-final", "2", "--no-plot",
                     "--no-progress", "--out", str(out)]) == 0
    header = next(csv.reader(open(out / "lyapunov.csv")))
    units = {r["name"]: r["unit"] for r in csv.DictReader(open(out / "lyapunov.units.csv"))}
    assert list(units) == header
    assert units["max_V4_dot"] == ELEMENTS["V4_dot"][0]
    assert units["median_X1e_norm_where_fails"] == ELEMENTS["X1e1"][0]
    assert units["median_abs_psi_e_where_fails"] == ELEMENTS["psi_e"][0]
    meta = json.loads((out / "metadata.json").read_text())
    assert {k: v["unit"] for k, v in meta["columns"].items()} == units
    info = output.column_info(certificate.CSV_COLUMNS)
    for k in ("rho1", "rho2", "rho3"):
        assert info[k]["unit"] == ELEMENTS[k][0]
    assert info["gamma_all"]["unit"] == "1/s"


def test_every_file_is_on_disk_before_metadata_vouches_for_it(tmp_path, monkeypatch):
    """metadata.json (with every file's size and SHA-256) was synced to disk, the files it
    names were not: after a power cut the set could claim files whose data was lost (a
    summary.csv cut short). Each file is synced before metadata.json is written."""
    import os
    synced, order = set(), []
    real_fsync = os.fsync

    def fsync(fd):
        name = os.path.basename(os.readlink(f"/proc/self/fd/{fd}"))
        synced.add(name)
        order.append(name)
        return real_fsync(fd)
    monkeypatch.setattr(os, "fsync", fsync)
    with output.OutputSet(tmp_path / "out") as o:
        for name in ("a.csv", "b.npz"):
            (o.dir / name).write_text("data\n")
        o.commit({"what": "test"})
    assert {"a.csv", "b.npz"} <= synced
    assert order.index(output.METADATA) > max(order.index("a.csv"), order.index("b.npz"))


def _unenterable(monkeypatch, blocked):
    """Path.stat of anything inside ``blocked`` fails as for a user who cannot search it (the
    tests may run as root, for whom no permission bit stops anything)."""
    real = pathlib.Path.stat

    def stat(self, *args, **kw):
        if blocked in pathlib.Path(os.path.abspath(self)).parents:
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real(self, *args, **kw)
    monkeypatch.setattr(pathlib.Path, "stat", stat)


def test_an_out_inside_a_folder_that_cannot_be_entered_is_bad_input(tmp_path, monkeypatch,
                                                                     capsys):
    """--out /root/x as a user: Path.exists raised PermissionError, and every command ended
    with 'error: Permission denied: /root/x', exit 1, naming neither --out nor the folder."""
    from odin import cli
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    _unenterable(monkeypatch, blocked)
    says = (f"--out {blocked / 'x'}: the folder {blocked} cannot be entered (Permission "
            "denied); choose another path")
    with pytest.raises(errors.InputError) as e:
        output.check_writable(blocked / "x")
    assert str(e.value) == says
    with pytest.raises(errors.InputError, match=re.escape(
            f"--save {blocked / 'a' / 't.toml'}: the folder {blocked} cannot be entered")):
        output.check_file_writable(blocked / "a" / "t.toml", "--save")
    assert cli.main(["sim", "--t-final", "0.5", "--no-plot", "--out", str(blocked / "x")]) == 2
    assert capsys.readouterr().err.strip().endswith(says)


def test_an_out_whose_folders_cannot_be_made_names_the_folder_that_exists(tmp_path,
                                                                           monkeypatch):
    """--out ro/a/b under a read-only ro said 'cannot write beside it in ro/a', a folder that
    does not exist."""
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.mkdir

    def mkdir(path, *args, **kw):       # what pathlib and tempfile make folders with
        if ro in pathlib.Path(path).parents:
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real(path, *args, **kw)
    monkeypatch.setattr(os, "mkdir", mkdir)
    with pytest.raises(errors.InputError) as e:
        output.check_writable(ro / "a" / "b")
    assert str(e.value) == (f"--out {ro / 'a' / 'b'}: cannot make the folder {ro / 'a'} in "
                            f"{ro} (Permission denied); choose a writable folder")
    with pytest.raises(errors.InputError) as e:
        output.check_writable(ro / "b")
    assert f"cannot write beside it in {ro} (Permission denied)" in str(e.value)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root enters any folder: the permission bits stop nothing")
def test_a_real_folder_without_search_permission(tmp_path):
    from odin import cli
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    blocked.chmod(0o600)
    try:
        assert cli.main(["sim", "--t-final", "0.5", "--no-plot",
                         "--out", str(blocked / "x")]) == 2
    finally:
        blocked.chmod(0o700)


def test_another_commands_results_left_in_a_folder_are_named(tmp_path, capsys):
    """odin sim --out DIR over a Monte Carlo set left summary.csv beside the new run with no
    word, and metadata.json no longer listed it."""
    from odin import cli
    out = tmp_path / "o"
    assert cli.main(["montecarlo", "-n", "2", "--t-final", "0.5", "--no-plot", "--no-progress",
                     "--out", str(out)]) == 0
    capsys.readouterr()
    assert cli.main(["sim", "--t-final", "0.5", "--no-plot", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert (f"warning: {out} also holds summary.csv, summary.units.csv of the results written "
            "there before (") in err
    assert "give each command its own folder" in err
    meta = json.loads((out / "metadata.json").read_text())
    assert "summary.csv" not in meta["files"] and (out / "summary.csv").is_file()
    # a command over its own earlier set: nothing to say
    own = tmp_path / "own"
    assert cli.main(["sim", "--t-final", "0.5", "--out", str(own)]) == 0
    capsys.readouterr()
    assert cli.main(["sim", "--t-final", "0.5", "--no-plot", "--out", str(own)]) == 0
    assert "also holds" not in capsys.readouterr().err


def test_a_non_utf8_path_is_printed_as_its_own_bytes_on_stderr(tmp_path):
    """An --out of non-UTF-8 bytes was printed as '\\udcff' in error and interrupt lines (the
    'wrote' lines on stdout were right), so a command a message suggests could not be pasted."""
    import subprocess
    import sys
    bad = os.fsencode(tmp_path) + b"/bad\xff\xfe/f"
    (tmp_path / os.fsdecode(b"bad\xff\xfe")).write_text("a file, not a folder")
    out = subprocess.run([sys.executable, "-m", "odin", "sim", "--t-final", "0.5", "--no-plot",
                          "--out", bad], capture_output=True, timeout=120)
    assert out.returncode == 2
    assert b"bad\xff\xfe" in out.stderr and b"\\udcff" not in out.stderr, out.stderr
    assert out.stderr.startswith(b"error: --out " + bad + b": ")
