"""Hostile input, third round: what a review found accepted silently or refused with a
misleading message (docs/reliability.md). Each test gives the input through the command line,
as a user would, and checks the exit code and that the one-line message names the option,
key or file, the condition and the value."""
import numpy as np
import pytest
from conftest import one_line_error

from odin import mission
from odin.commands import montecarlo as montecarlo_cmd
from odin.commands import sim as sim_cmd

MC = ["-n", "2", "--preset", "fast", "--t-final", "2", "--no-plot", "--no-progress"]


@pytest.mark.parametrize("argv,says", [
    (["--worst", "-1"], "--worst must be >= 0: got -1"),
    (["--radius", "1e300"], "--radius must be > 0 and at most 1e15 m: got 1e+300"),
    (["--radius", "inf"], "--radius must be > 0 and at most 1e15 m: got inf"),
    (["--draw", "model_error.d_l=0.7:1.3", "--draw", "model_error.d_l=0.8:1.2"],
     "--draw model_error.d_l is given twice: 0.7:1.3, 0.8:1.2"),
    (["--sample-time", "0.05", "--draw", "model_error.d_l=0.5:1.5", "--departure",
      "model_error.d_l=2"],
     "model_error.d_l is both set (--departure) and drawn (--draw)"),
])
def test_monte_carlo_refuses_before_any_run(argv, says, tmp_path, capsys, monkeypatch):
    ran = []
    monkeypatch.setattr(montecarlo_cmd.montecarlo, "sweep", lambda *a, **k: ran.append(a))
    assert montecarlo_cmd.main(MC + argv + ["--out", str(tmp_path / "mc")]) == 2
    assert says in one_line_error(capsys)
    assert not ran and not (tmp_path / "mc").exists()


def test_the_radius_bound_itself_is_accepted(tmp_path, capsys):
    # 1e15 m passes the option check; the runs then fail or not on their own merits, but
    # the option is not what is refused
    assert montecarlo_cmd.main(MC + ["--radius", "1e15", "--out", str(tmp_path / "mc")]) != 2
    assert "--radius" not in capsys.readouterr().err


@pytest.mark.parametrize("argv,says", [
    (["--gain", "k4=16", "--gain", "k4=20"], "--gain k4 is given twice: k4=16, k4=20"),
    (["--departure", "sensors.sigma_x=0.1", "--departure", "sensors.sigma_x=0.2"],
     "--departure sensors.sigma_x is given twice: 0.1 and 0.2"),
])
def test_an_option_value_given_twice_is_refused(argv, says, tmp_path, capsys):
    assert sim_cmd.main(argv + ["--no-plot", "--out", str(tmp_path / "s")]) == 2
    assert says in one_line_error(capsys)


def test_distinct_gains_and_departures_still_combine(tmp_path, capsys):
    assert sim_cmd.main(["--preset", "fast", "--t-final", "1", "--sample-time", "0.05",
                         "--gain", "k4=16", "--gain", "k3=2", "--departure",
                         "model_error.d_l=1.1", "--departure", "model_error.J=1.05",
                         "--no-plot", "--out", str(tmp_path / "s")]) == 0


def test_a_huge_waypoint_is_refused_by_name(tmp_path, capsys):
    f = tmp_path / "huge.csv"
    f.write_text("x,y\n0,0\n1e300,0\n")
    assert sim_cmd.main(["--preset", "fast", "--mission", str(f), "--no-plot", "--out",
                         str(tmp_path / "s")]) == 2
    assert f"--mission {f}: waypoint 1 x must be at most 1e15 m in magnitude: got 1e300" \
        in one_line_error(capsys)


def _final_state(out):
    return np.load(out / "timeseries.npz")["x"][-1]


def test_a_byte_order_mark_is_skipped(tmp_path, capsys):
    """Files saved with a UTF-8 byte-order mark (Excel's CSV, Windows editors) read as the
    same files without it: the same run to the last bit."""
    csv_text = "x,y\r\n0,0\r\n300,0\r\n"
    toml_text = 'preset = "fast"\n[solver]\nt_final = 2.0\n'
    runs = {}
    for bom in (b"", b"\xef\xbb\xbf"):
        tag = "bom" if bom else "plain"
        m = tmp_path / f"{tag}.csv"
        m.write_bytes(bom + csv_text.encode())
        s = tmp_path / f"{tag}.toml"
        s.write_bytes(bom + toml_text.encode())
        assert sim_cmd.main(["--preset", "fast", "--mission", str(m), "--no-plot", "--out",
                             str(tmp_path / f"m-{tag}")]) == 0
        assert sim_cmd.main(["--scenario", str(s), "--no-plot", "--out",
                             str(tmp_path / f"s-{tag}")]) == 0
        runs[tag] = (_final_state(tmp_path / f"m-{tag}"), _final_state(tmp_path / f"s-{tag}"))
    for a, b in zip(runs["plain"], runs["bom"]):
        assert np.array_equal(a, b)
    # and a scenario file's [mission] table behind a byte-order mark
    f = tmp_path / "bom_mission.toml"
    f.write_bytes(b'\xef\xbb\xbfpreset = "fast"\n[mission]\nwaypoints = [[0, 0], [300, 0]]\n')
    s, m = mission.load_scenario(f)
    assert m.waypoints == ((0.0, 0.0), (300.0, 0.0))


def test_a_mission_of_one_leg_says_it_has_no_later_legs(tmp_path, capsys):
    f = tmp_path / "one.csv"
    f.write_text("x,y\n0,0\n300,0\n")
    assert sim_cmd.main(["--preset", "fast", "--mission", str(f), "--no-plot", "--out",
                         str(tmp_path / "s")]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines()
                if ln.startswith("real vehicle:"))
    assert "after the first leg none (one leg)" in line and "nan" not in line, line


@pytest.mark.parametrize("argv,says", [
    (["--substeps", "300"], "--substeps 300 sets the sub-steps of the sampled-data "
                            "controller, and this run has none: give --sample-time"),
    (["--pdf"], "--pdf changes the figure, and --no-plot draws none"),
    (["--pdf", "--north-east"], "--pdf and --north-east change the figure, and --no-plot"),
])
def test_an_option_that_cannot_act_is_refused(argv, says, tmp_path, capsys):
    assert sim_cmd.main(argv + ["--no-plot", "--out", str(tmp_path / "s")]) == 2
    assert says in one_line_error(capsys)
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("toml,says", [
    ("[environment]\nv_Ecx = 5\n", "[environment] acts on the full model (1) only"),
])
def test_a_setting_that_cannot_act_is_said(toml, says, tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(toml)
    assert sim_cmd.main(["--scenario", str(f), "--t-final", "60", "--no-plot", "--out",
                         str(tmp_path / "s")]) == 0
    err = capsys.readouterr().err
    assert f"warning: {says}" in err, err


def test_the_shipped_scenarios_and_presets_warn_of_nothing(tmp_path, capsys):
    """Every setting of the shipped files acts: the new warnings stay silent on them."""
    import warnings
    from odin import loader, params, scenario
    shipped = sorted(loader.package_data("scenarios").glob("*.toml"))
    assert len(shipped) >= 3
    for s in [params.paper(), params.fast()] + [mission.load_scenario(p)[0] for p in shipped]:
        with warnings.catch_warnings():
            warnings.simplefilter("error", params.UnusedSettingWarning)
            params.validate(s)


def test_north_east_with_an_animation_and_no_figure_still_acts(tmp_path, monkeypatch):
    """--north-east orients the animation too: with --animate it is not refused under
    --no-plot, and the animation receives it."""
    from odin import animate
    got = {}

    def save(result, stem, **kw):
        got.update(kw)
        path = stem.with_suffix(".gif")
        path.write_bytes(b"GIF89a")
        return path
    monkeypatch.setattr(animate, "save", save)
    assert sim_cmd.main(["--preset", "fast", "--t-final", "1", "--animate", "--north-east",
                         "--no-plot", "--out", str(tmp_path / "s")]) == 0
    assert got.get("north_east") is True


def test_a_swallowed_interrupt_stops_the_next_comparison_run():
    """CasADi's wrappers can clear the KeyboardInterrupt of Ctrl-C or SIGTERM; the handler's
    flag then stops the next closed-loop run of odin compare (baselines.loop.run), but only
    while the command watches for it: a flag left from an earlier interrupt stops nothing."""
    from odin import errors, params
    from odin.baselines import loop, paper
    s = params.fast().replace(solver={"t_final": 0.1}, controller={"sample_time": 0.02})
    loop.run(s, paper.Paper())           # runs: no interrupt
    with errors.watching_sigint():
        errors._INTERRUPT.set()
        with pytest.raises(KeyboardInterrupt):
            loop.run(s, paper.Paper())
    errors._INTERRUPT.set()              # outside a watch: stale, ignored
    try:
        errors.interrupt_point()
    finally:
        errors._INTERRUPT.clear()
