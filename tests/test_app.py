"""odin app, the design page: its model without a browser (file access, validation by the
CLI's code, the conditions next to the gains, the work cap), hostile websocket messages, and
the page itself in headless Chromium (Debian's, driven by Playwright): it loads, a dragged gain
slider changes the plotted path to the run of the new gain, an inadmissible gain shows the
failed condition, the exported TOML reproduces the displayed run through `odin sim`, hostile
changes from the page are refused, Ctrl-C stops the server with exit 130 and one line.

Skips with the reason when the extra `app` (Bokeh, Playwright) or /usr/bin/chromium is
absent. Every wait has a timeout.
"""
import json
import math
import os
import pathlib
import re
import subprocess
import sys
import time
import tomllib

import numpy as np
import pytest

pytest.importorskip("bokeh", reason="the extra 'app' (Bokeh) is not installed: "
                                    "pip install -e '.[app]'")

from odin import app, cli, errors, params, scenario  # noqa: E402

WAIT_MS = 60_000        # every browser wait: generous for a loaded 2-core machine

# Section 6 numbers by hand: m = 125 + 62.5 = 187.5 kg, tau_ud = 10 m = 1875 N, the bounds
# (8) give max|tau_Eu| = 1.5 m = 281.25 N, max|tau_Ev| = 0.8 m = 150 N.
M = 187.5
TAU_UD = 10 * M
EU, EV = 1.5 * M, 0.8 * M


def margin_47(k21, k22):
    """|tau_ud| - ||(k21 + max|tau_Eu|, k22 + max|tau_Ev|)||, written out from (47)."""
    return TAU_UD - math.hypot(k21 + EU, k22 + EV)


# ----------------------------------------------------------------------------- no browser

def test_files_only_inside_the_folder(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    outside = tmp_path / "secret.toml"
    outside.write_text('preset = "fast"\n')
    (folder / "link.toml").symlink_to(outside)
    (folder / "ok.toml").write_text('preset = "fast"\n[gains]\nk3 = 5.0\n')
    for bad in ("../secret.toml", "/etc/passwd", "a/b.toml", "..", ".hidden.toml", "x\0.toml",
                "link.toml", "", "a" * 300, 17, None):
        with pytest.raises(app.AppError):
            app.load_from(folder, bad)
    assert app.load_from(folder, "ok.toml").gains.k3 == 5.0
    offered = app.sources(folder)
    assert "file ok.toml" in offered
    with pytest.raises(app.AppError):       # offered by name, refused when read
        offered["file link.toml"]()
    with pytest.raises(app.AppError):
        app.export_toml(folder, "../escape", params.fast())
    assert not (tmp_path / "escape.toml").exists()


def test_page_refuses_what_the_cli_refuses(tmp_path, capsys):
    """The page's message for inadmissible settings is the one `odin sim` prints for the same
    scenario file (the same validation code, called from both)."""
    tables = app.tables_of(params.fast())
    tables["gains"]["k21"] = 1700.0
    with pytest.raises(params.ParameterError) as page:
        app.build(tables)
    path = tmp_path / "bad.toml"
    path.write_text(scenario.to_toml(scenario.from_dict(tables)))
    rc = cli.main(["sim", "--scenario", str(path), "--no-plot", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    # the command line also names the file that set the gains; the page has no file
    assert rc == 2 and err == f"error: {page.value}; set by [gains] k21, [gains] k22 in {path}"
    assert "condition (47) fails" in err
    # a departure field goes through the CLI's --departure parser, its message naming the
    # page's field instead of the option
    with pytest.raises(Exception) as dep:
        app.build(app.tables_of(params.fast()), ["sensors.nonsense=1"])
    with pytest.raises(Exception) as via_cli:
        cli.departures(params.fast(), ["sensors.nonsense=1"])
    assert str(via_cli.value).startswith("--departure: unknown key")
    assert str(dep.value) == str(via_cli.value).replace("--departure", "departure", 1)


def test_gain_conditions_by_hand():
    s = params.fast().replace(gains={"k21": 1500.0, "beta_u1": 1.5, "k3": -1.0})
    c = app.gain_conditions(s)
    fails = -margin_47(1500.0, 600.0)          # 57.7058 N by hand
    assert fails > 0
    for name in ("k21", "k22"):
        ok, text = c[name][-1]
        assert not ok and f"FAILS by {fails:.6g} N" in text
    assert c["beta_u1"] == [(False, "Lemma 3.3 needs gains.beta_u1 >= 2: got 1.5")]
    assert not c["k3"][0][0] and "gains.k3 must be positive" in c["k3"][0][1]
    assert all(ok for ok, _ in c["k4"]) and all(ok for ok, _ in c["beta_r1"])
    ok, text = app.gain_conditions(params.fast())["k21"][-1]
    assert ok and f"margin {margin_47(600.0, 600.0):.6g} N" in text


def test_work_cap():
    tables = app.tables_of(params.fast())
    tables["controller"]["sample_time"] = 1e-4      # 600 000 controller samples in 60 s
    with pytest.raises(app.AppError, match="at most"):
        app.build(tables)
    tables = app.tables_of(params.fast())
    tables["solver"]["dt"] = 1e-3                   # 60 001 output samples
    with pytest.raises(app.AppError, match="output samples"):
        app.build(tables)


# ----------------------------------------------------------------------------- missions

def test_the_pages_mission_is_the_clis(tmp_path):
    """A shipped scenario with a [mission] (the lawnmower survey): the page's settings give
    the scenario `odin sim --scenario survey` runs (cli.scenario, mission applied), and the
    export, read back by the CLI, gives it again (odin sim applies the exported [mission] to
    the exported settings before it)."""
    from odin import mission
    offered = app.sources(tmp_path)
    tables = app.tables_of(offered["shipped survey"]())
    tables["mission"] = app.source_mission(tmp_path, "shipped survey")
    assert tables["mission"]["pattern"]["type"] == "lawnmower"
    s, warns, plan, base = app.build_run(tables)
    sim_parser = dict(cli.leaf_parsers())[("odin", "sim")]
    s_cli = cli.scenario(sim_parser.parse_args(["--scenario", "survey"]))
    assert s == s_cli
    assert len(plan.waypoints) == 12                 # 6 lines of the 200 m x 100 m box
    assert base.solver.t_final == 60.0 and s.solver.t_final > 300.0
    path = app.export_toml(tmp_path, "survey_again", base, tables["mission"])
    again = cli.scenario(sim_parser.parse_args(["--scenario", str(path)]))
    assert again == s
    s2, _ = mission.load_scenario(path)
    assert s2 == base


def test_a_pattern_from_the_mission_box():
    """The box's fields become a [mission] table with a pattern; odin.mission builds it."""
    tbl = app.mission_table("lawnmower", {"length": "100", "width": "40", "spacing": " 20 ",
                                          "x0": ""}, {"speed": "2.5", "loiter_time": ""})
    assert tbl == {"pattern": {"type": "lawnmower", "length": 100, "width": 40,
                               "spacing": 20}, "speed": 2.5}
    s, _, plan, base = app.build_run({**app.tables_of(params.fast()), "mission": tbl})
    # by hand: lines at y = 0, 20, 40, flown out and back along x in [0, 100]
    assert plan.waypoints.tolist() == [[0, 0], [100, 0], [100, 20], [0, 20], [0, 40],
                                       [100, 40]]
    assert app.mission_table("none", {}, {}) is None
    assert app.mission_table("the scenario's", {}, {}, {"waypoints": [[0, 0], [50, 0]]}) == \
        {"waypoints": [[0, 0], [50, 0]]}


@pytest.mark.parametrize("kind, pattern, keys, says", [
    ("lawnmower", {"spacing": "-5"}, {}, "spacing must be a positive number"),
    ("lawnmower", {"length": "abc"}, {}, "lawnmower.length: 'abc' is not a number"),
    ("circle", {}, {"loiter_direction": "0"}, "loiter_direction"),
    ("racetrack", {"no_such": "1"}, {}, "no parameter 'no_such'"),
    ("circle", {}, {"tau_rd_max": "1"}, "no key 'tau_rd_max' on the page"),
    ("the scenario's", {}, {}, "has no [mission] table"),
    ("bogus", {}, {}, "not one of")])
def test_bad_mission_fields_are_refused_naming_them(kind, pattern, keys, says):
    with pytest.raises(errors.InputError, match=re.escape(says)):
        tbl = app.mission_table(kind, pattern, keys)
        app.build_run({**app.tables_of(params.fast()), "mission": tbl})


@pytest.mark.parametrize("kind, pattern, keys, says", [
    ("racetrack", {"laps": "100000000"}, {}, "1000000001 waypoints"),
    ("racetrack", {"points_per_turn": "100000000"}, {}, "200000003 waypoints"),
    ("lawnmower", {"heading": "inf"}, {}, "heading must be a finite number"),
    ("circle", {"start_angle": "nan"}, {}, "start_angle must be a finite number"),
    ("lawnmower", {"width": "1e15", "spacing": "1e-300"}, {}, "more than MAX_WAYPOINTS"),
    ("circle", {}, {"loiter_radius": "1e300"}, "loiter_radius must be a finite number"),
    ("lawnmower", {}, {"loiter_time": "40000"}, "take about 40"),
    ("lawnmower", {"length": "1\n[solver]\nt_final = 1e9"}, {}, "is not a number"),
    ("lawnmower", {"length": "100 # a comment"}, {}, "is not a number")])
def test_hostile_mission_fields_are_refused_at_once(kind, pattern, keys, says):
    """Refused with one message naming the field, before any guidance is planned (within a
    second, where planning the longest would take minutes or never end)."""
    t0 = time.perf_counter()
    with pytest.raises(errors.InputError, match=re.escape(says)):
        tbl = app.mission_table(kind, pattern, keys)
        app.build_run({**app.tables_of(params.fast()), "mission": tbl})
    assert time.perf_counter() - t0 < 1.0


def test_the_work_cap_names_the_missions_numbers():
    """By hand: the default lawnmower (200 m x 100 m, 20 m apart: 11 legs, 6 x 200 m + 5 x
    20 m = 1300 m) at the scenario's speed tau_ud0 / d_l = 1875 / 468 m/s (324.48 s), and a
    100-s loiter: 424.48 s, 212 240 controller samples at Ts = 2 ms."""
    tables = app.tables_of(params.fast().replace(controller={"sample_time": 0.002}))
    tables["mission"] = app.mission_table("lawnmower", {}, {"loiter_time": "100"})
    with pytest.raises(app.AppError, match=r"mission 'mission': 11 legs at their speeds and "
                                           r"the loiter \(100 s\) take about 424.48 s: 212240 "
                                           r"controller samples at Ts = 0.002 s"):
        app.build_run(tables)


@pytest.mark.parametrize("table", [
    {"waypoints": [[0.0, 0.0], [120.5, -3.0]], "speeds": [2, 3.5], "name": 'a "quoted" name',
     "loiter_direction": -1},
    {"pattern": {"type": "circle", "radius": 25.0, "points": 8}, "lookahead": 1e-3},
    {"pattern": {"type": "racetrack", "length": 80.0}, "acceptance_radius": 4.0,
     "loiter_time": 0.0},
    {"name": "boat \U0001f6a2 \\ \" \n\t end", "a b": 1, "": 2, "a.b": {"c d": [1, [2.5, -0.0]]},
     'x"]\n[solver]\nt': 1e-320}])
def test_mission_table_as_toml_reads_back(table):
    text = scenario.toml_table("mission", table)
    assert tomllib.loads(text)["mission"] == table


def test_host_and_port_checks():
    assert app.check_host("127.0.0.1") == ("127.0.0.1", True)
    assert app.check_host("::1") == ("::1", True)
    assert app.check_host("0.0.0.0") == ("0.0.0.0", False)
    with pytest.raises(app.errors.InputError, match="--host"):
        app.check_host("example.com")
    r = subprocess.run([sys.executable, "-m", "odin", "app", "--port", "70000"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "error: --port 70000: must be 0 (a free port) .. 65535"]


# ----------------------------------------------------------------------------- the server

@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("app-folder")
    run = app.Running(folder, timeout=180)
    run.folder = folder
    yield run
    run.close()


def _alive(url, timeout=30):
    import urllib.request
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return r.status == 200 and b"bokeh" in r.read().lower()


@pytest.mark.slow
def test_listens_on_loopback_only(server):
    """The kernel's table of listening sockets: the page's port is bound to 127.0.0.1 only."""
    assert server.url.startswith("http://127.0.0.1:")
    port = int(server.url.rsplit(":", 1)[1].strip("/"))
    tables = [pathlib.Path("/proc/net/tcp"), pathlib.Path("/proc/net/tcp6")]
    if not tables[0].exists():
        pytest.skip("no /proc/net/tcp on this system")
    bound = []
    for t in tables:
        if t.exists():
            for line in t.read_text().splitlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                addr, p = local.split(":")
                if int(p, 16) == port and state == "0A":       # 0A: LISTEN
                    bound.append(addr)
    assert bound == ["0100007F"], bound                        # 127.0.0.1, little-endian


@pytest.mark.slow
def test_hostile_websocket_messages(server):
    """Garbage, oversized and forged messages on the page's websocket close that connection
    (or are answered with an error); the server keeps serving new pages."""
    from tornado import httpclient, websocket
    from tornado.ioloop import IOLoop
    base = server.url.replace("http://", "ws://") + "ws"

    async def attack():
        outcomes = []
        # no session token, and a foreign origin: refused at the handshake, or closed at once
        for headers in ({}, {"Origin": "http://evil.example"}):
            req = httpclient.HTTPRequest(base, headers=headers, request_timeout=20)
            outcomes.append(await answer(req, ["bokeh", "x" * 50], []))
        # a real session token (from the page), then hostile frames
        import urllib.request
        html = urllib.request.urlopen(server.url, timeout=30).read().decode()
        token = re.search(r'"token":\s*"([^"]+)"', html).group(1)
        origin = server.url.rstrip("/")
        for frames in (["not json at all"], ["{}", "{}", "{}"],
                       ['{"msgid": "1", "msgtype": "PATCH-DOC"}', "{}",
                        '{"events": [{"kind": "ModelChanged", "model": {"id": "nope"}, '
                        '"attr": "value", "new": "../../etc/passwd"}]}'],
                       ['{"msgid": "2", "msgtype": "NO-SUCH-TYPE"}', "{}", "{}"],
                       ["x" * (app.MAX_MESSAGE_BYTES + 10)], [b"\x00\xff" * 100]):
            req = httpclient.HTTPRequest(base, headers={"Origin": origin}, request_timeout=20)
            outcomes.append(await answer(req, ["bokeh", token], frames))
        return outcomes

    async def answer(req, protocols, frames):
        """'refused' (handshake), 'closed' (by the server), 'error' (an ERROR reply) or
        'silent' (nothing within 2 s), after sending ``frames``."""
        import asyncio
        try:
            c = await websocket.websocket_connect(req, subprotocols=protocols)
        except Exception:   # noqa: BLE001 - the handshake failed: refused
            return "refused"
        try:
            got = []
            if frames:
                for _ in range(3):                          # the ACK: three frames
                    got.append(await asyncio.wait_for(c.read_message(), 20))
            for f in frames:
                await c.write_message(f, binary=isinstance(f, bytes))
            while True:
                msg = await asyncio.wait_for(c.read_message(), 2)
                if msg is None:
                    return "closed"
                if '"ERROR"' in str(msg):
                    return "error"
        except asyncio.TimeoutError:
            return "silent"
        except Exception:   # noqa: BLE001 - the server closed it
            return "closed"
        finally:
            c.close()

    out = IOLoop.current().run_sync(attack, timeout=120)
    assert out[:2] in (["refused", "refused"], ["closed", "refused"]), out
    # a frame that is not a message is dropped ('silent'), a bad message is answered with an
    # error or closes its connection; none stops the server
    assert out[2] in ("silent", "closed", "error") and \
        all(o in ("closed", "error") for o in out[3:]), out
    assert _alive(server.url)
    assert server.proc.poll() is None


# ----------------------------------------------------------------------------- the browser

NO_BROWSER = app.browser_missing()
def browser_test(fn):
    """A test in the browser: skipped without one; slow (a browser and a server start)."""
    return pytest.mark.slow(pytest.mark.skipif(NO_BROWSER is not None,
                                               reason=f"no browser: {NO_BROWSER}")(fn))


@pytest.fixture(scope="module")
def page(server, tmp_path_factory):
    if NO_BROWSER:
        pytest.skip(NO_BROWSER)
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        ctx = app.launch_browser(p, tmp_path_factory.mktemp("chromium"))
        try:
            pg = ctx.new_page()
            pg.set_default_timeout(WAIT_MS)
            pg.errors = []
            pg.on("pageerror", lambda e: pg.errors.append(str(e)))
            pg.goto(server.url, timeout=WAIT_MS)
            wait_run(pg, 1)
            yield pg
        finally:
            ctx.close()


def model(pg, name, attr):
    return pg.evaluate(f"() => Bokeh.documents[0].get_model_by_name({name!r}).{attr}")


def set_model(pg, name, attr, value):
    pg.evaluate(f"() => {{ Bokeh.documents[0].get_model_by_name({name!r}).{attr} = "
                f"{json.dumps(value)}; }}")


def runs(pg):
    return pg.evaluate("() => window.odin_latency ? window.odin_latency.runs : 0")


def wait_run(pg, n):
    """Until the page has drawn its n-th run since it loaded (the first is in the document)."""
    if n <= 1:
        pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                             "Bokeh.documents[0].get_model_by_name('run').data.t.length > 0",
                             timeout=WAIT_MS)
        return
    pg.wait_for_function(f"() => window.odin_latency && window.odin_latency.rendered >= {n - 1}",
                         timeout=WAIT_MS)


def wait_text(pg, name, needle):
    pg.wait_for_function(f"() => Bokeh.documents[0].get_model_by_name({name!r}).text"
                         f".includes({json.dumps(needle)})", timeout=WAIT_MS)
    return model(pg, name, "text")


def load(pg, label):
    """Choose a scenario on the page and wait until its run is drawn (through another one
    first when it is the one shown: choosing the same again changes nothing)."""
    if model(pg, "source", "value") == label:
        load(pg, "preset paper" if label != "preset paper" else "preset fast")
    n = pg.evaluate("() => window.odin_latency ? (window.odin_latency.rendered || 0) : 0")
    set_model(pg, "source", "value", label)
    pg.wait_for_function(f"() => window.odin_latency && window.odin_latency.rendered > {n} "
                         "&& window.odin_latency.t0 === null", timeout=WAIT_MS)
    wait_text(pg, "status", "ran 60 s")


def data(pg, column):
    return np.array(pg.evaluate(f"() => Array.from(Bokeh.documents[0].get_model_by_name('run')"
                                f".data[{column!r}])"), dtype=float)


@browser_test
def test_page_loads(page):
    status = wait_text(page, "status", "ran 60 s")
    assert "1201 samples" in status
    assert len(data(page, "x")) == 1201
    assert model(page, "gain_k21", "value") == params.Gains().k21     # the paper's preset
    text = wait_text(page, "gains_check", "slowest time constant")
    assert "condition (47)" in text
    # the strip of the paper's preset (continuous, so drawn at Ts = 0.01 s): its "as set"
    # cell is the RMS position error over 30-60 s of that run, computed here from the
    # run's own columns (odin.sampled, the code odin sim --sample-time 0.01 runs)
    strip = wait_text(page, "robustness_strip", "RMS position")
    assert strip.count("<td") == 7 and "Ts = 0.01 s" in strip
    page.get_by_text("mass, inertia +20 %").first.wait_for(state="visible", timeout=WAIT_MS)
    from odin import loader, robustness, sampled
    s = params.paper().replace(controller={"sample_time": 0.01,
                                           "substeps": robustness.substeps(0.01)})
    r = sampled.run(s, loader.library(s.solver.saturation))
    late = r.t >= 30.0 - 1e-9
    e = r.diag["errors"]
    rms = np.sqrt(np.mean(e[late, 0] ** 2 + e[late, 1] ** 2))
    assert f"as set<br><b>{rms:.3g} m</b>" in strip
    assert page.errors == []


@browser_test
def test_dragging_a_gain_changes_the_path(page, server):
    """A real mouse drag on the k21 slider: the plotted path becomes the run of the gain the
    slider now shows (computed here by odin.sampled, the code odin sim runs)."""
    from odin import loader, sampled
    before = data(page, "x")
    n = runs(page)
    handle = page.locator(".odin-gain-k21 .noUi-handle")
    box = handle.bounding_box(timeout=WAIT_MS)
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(box["x"] + 60, box["y"] + box["height"] / 2, steps=6)
    page.mouse.up()
    k21 = model(page, "gain_k21", "value")
    assert k21 > 1
    s = params.paper().replace(gains={"k21": k21})
    r = sampled.run(s, loader.library(s.solver.saturation))
    page.wait_for_function(f"() => window.odin_latency.rendered > {n}", timeout=WAIT_MS)
    # until the run of the value the slider shows is drawn: the drag's changes coalesce on
    # the server, and under load a run of an earlier value of the drag can be drawn (every
    # change answered, as far as the browser knows) while the last one is still being
    # computed; so wait for the condition itself, then check it exactly
    deadline = time.monotonic() + WAIT_MS / 1000
    while not np.array_equal(after := data(page, "x"), r.state("x")) \
            and time.monotonic() < deadline:
        time.sleep(0.2)
    page.wait_for_function("() => window.odin_latency.t0 === null && "
                           "window.odin_latency.rendered === window.odin_latency.runs",
                           timeout=WAIT_MS)
    assert not np.array_equal(before, after)
    np.testing.assert_array_equal(after, r.state("x"))
    np.testing.assert_array_equal(data(page, "y"), r.state("y"))
    assert model(page, "gain_k21", "value") == k21
    assert page.errors == []


# which of the functions of a set (window.odin_bokeh_paint: Bokeh's own, window.odin_page_paint:
# the page's) are those BokehJS uses now
IN_FORCE = """() => {
    const f = window.%s;
    const P = Bokeh.require("models/plots/plot").PlotView.prototype;
    return [
        Bokeh.require("core/visuals/visual").VisualProperties.prototype._get_css_value
            === f.css_value,
        Object.getOwnPropertyDescriptor(P, "base_font_size").get === f.font_size.get,
        Bokeh.require("core/dom").InlineStyleSheet.prototype._update === f.sheet,
        Bokeh.require("models/renderers/renderer").RendererView.prototype.update_position
            === f.position,
        P._actual_paint === f.paint];
}"""


@browser_test
def test_fast_paint_draws_the_same_pixels(page):
    """odin.app.JS_FAST_PAINT is in force with the Bokeh installed (else the page would be
    slower, not wrong), and it changes no pixel: the same run drawn with Bokeh's own CSS
    lookups, font-size reads, stylesheet writes and element positions, then with the page's,
    gives the same image of the plots; and the elements of the renderers end where Bokeh
    puts them."""
    assert page.evaluate("() => window.odin_fast_paint") is True
    grid = page.locator(".bk-GridPlot")

    def drawn(k21):
        n = runs(page)
        set_model(page, "gain_k21", "value", k21)
        page.wait_for_function(f"() => window.odin_latency.rendered > {n} && "
                               "window.odin_latency.rendered === window.odin_latency.runs",
                               timeout=WAIT_MS)
        # the check of these settings (the eigenvalues' plot): first the text that says it
        # is on its way, then the check itself
        wait_text(page, "gains_check", "runs once the settings rest")
        wait_text(page, "gains_check", "slowest time constant")
        page.evaluate("() => new Promise(done => requestAnimationFrame("
                      "() => requestAnimationFrame(() => setTimeout(done, 0))))")
        return grid.screenshot(timeout=WAIT_MS, animations="disabled")

    # where each renderer's element is: its stylesheets' text, and its box on the screen
    placed = """() => [...Bokeh.index.query(() => true)].filter(v => v.position != null
        && typeof v.position.css === "string" && v.el != null).map(v => [v.model.id,
        v.position.css, JSON.stringify(v.el.getBoundingClientRect())])"""
    load(page, "preset paper")
    fast = drawn(7.0)
    fast_placed = page.evaluate(placed)
    page.evaluate("() => window.odin_paint_patches(false)")
    try:
        assert page.evaluate("() => window.odin_fast_paint") is False
        assert page.evaluate(IN_FORCE % "odin_bokeh_paint") == [True] * 5
        assert page.evaluate(IN_FORCE % "odin_page_paint") == [False] * 5
        drawn(8.0)
        bokeh_own = drawn(7.0)
        own_placed = page.evaluate(placed)
    finally:
        page.evaluate("() => window.odin_paint_patches(true)")
    assert page.evaluate(IN_FORCE % "odin_page_paint") == [True] * 5
    assert len(fast) > 10_000                 # a picture of six plots, not an empty box
    assert fast == bokeh_own
    assert len(own_placed) > 20               # axes, grids, glyphs, spans of six plots
    assert sorted(fast_placed) == sorted(own_placed)
    assert page.errors == []


@browser_test
def test_html_label_placed_as_bokeh_places_it(page):
    """A renderer that places its element in the paint itself (an HTML label, none on the
    page today) is left to Bokeh by odin.app.JS_FAST_PAINT: its element ends where Bokeh's
    own functions put it."""
    load(page, "preset paper")
    placed = page.evaluate("""() => new Promise(done => {
        const plot = Bokeh.documents[0].get_model_by_name("fig_errors");
        const {HTMLLabel} = Bokeh.require("models/annotations");
        const label = new HTMLLabel({x: 30, y: 0, x_units: "data", y_units: "data",
                                     text: "an HTML label"});
        plot.add_layout(label);
        const view = () => [...Bokeh.index.query(v => v.model === plot)][0];
        const settle = (f) => requestAnimationFrame(() => requestAnimationFrame(
            () => setTimeout(f, 50)));
        const where = () => {
            const v = [...Bokeh.index.query(v => v.model === label)][0];
            const box = v.el.getBoundingClientRect();
            return [v.position.css, box.width, box.height];
        };
        const out = {};
        settle(() => {
            out.page = where();
            window.odin_paint_patches(false);
            view().request_paint();
            settle(() => {
                out.bokeh = where();
                window.odin_paint_patches(true);
                done(out);
            });
        });
    })""")
    assert placed["page"] == placed["bokeh"]
    assert "position: absolute" in placed["bokeh"][0]
    assert placed["bokeh"][1] > 20 and placed["bokeh"][2] > 5      # on the screen
    assert page.errors == []


@browser_test
def test_inadmissible_gain_shows_the_failed_condition(page):
    load(page, "preset fast")
    assert model(page, "gain_k21", "value") == 600
    wait_text(page, "cond_k21", "holds, margin")
    set_model(page, "gain_k21", "value", 1700)
    text = wait_text(page, "cond_k21", "FAILS")
    assert f"FAILS by {-margin_47(1700, 600):.6g} N" in text          # 243.455 N by hand
    # and on the screen, not only in the model (odin.app.JS_SET_TEXT writes the element)
    shown = page.get_by_text(f"FAILS by {-margin_47(1700, 600):.6g} N").first
    shown.wait_for(state="visible", timeout=WAIT_MS)
    status = wait_text(page, "status", "not run")
    assert "condition (47) fails" in status
    set_model(page, "gain_beta_u1", "value", 1.5)
    assert "Lemma 3.3 needs gains.beta_u1 &gt;= 2: got 1.5" in wait_text(page, "cond_beta_u1",
                                                                         "needs gains.beta_u1")
    set_model(page, "gain_beta_u1", "value", 2)
    set_model(page, "gain_k21", "value", 600)
    wait_text(page, "status", "ran 60 s")
    assert page.errors == []


@browser_test
def test_text_shown_after_its_view_is_drawn_again(page):
    """A condition's text reaches the screen after Bokeh has built its Div's view again (a
    new view and element: odin.app.JS_SET_TEXT keeps a Div's view only while its element is
    on the page)."""
    load(page, "preset fast")
    set_model(page, "gain_k21", "value", 1700)
    wait_text(page, "cond_k21", "FAILS")
    page.get_by_text(f"FAILS by {-margin_47(1700, 600):.6g} N").first.wait_for(
        state="visible", timeout=WAIT_MS)
    # the Div taken out of its row and put back: Bokeh builds a new view and element for it
    page.evaluate("""async () => {
        const div = Bokeh.documents[0].get_model_by_name('cond_k21');
        window.odin_old_markup = Bokeh.index.find_one(div).markup_el;
        const parent = [...Bokeh.documents[0].all_models].find(
            m => Array.isArray(m.children) && m.children.includes(div));
        const children = [...parent.children];
        parent.children = children.filter(c => c !== div);
        await new Promise(done => setTimeout(done, 200));
        parent.children = children;
        await new Promise(done => setTimeout(done, 200));
    }""")
    page.get_by_text(f"FAILS by {-margin_47(1700, 600):.6g} N").first.wait_for(
        state="visible", timeout=WAIT_MS)
    assert page.evaluate("() => window.odin_old_markup.isConnected") is False
    set_model(page, "gain_k21", "value", 1800)
    wait_text(page, "cond_k21", f"FAILS by {-margin_47(1800, 600):.6g} N")
    # in the element of cond_k21's view now on the page (cond_k22 shows (47) too)
    shown = page.evaluate("""() => {
        const el = Bokeh.index.find_one(Bokeh.documents[0].get_model_by_name('cond_k21'))
            .markup_el;
        return [el.isConnected, el.textContent];
    }""")
    assert shown[0] is True
    assert f"FAILS by {-margin_47(1800, 600):.6g} N" in shown[1]
    assert page.errors == []


@browser_test
def test_screenshot(page):
    """A full-page screenshot, written to the file ODIN_APP_SCREENSHOT names (the one of
    docs/app.md: ODIN_APP_SCREENSHOT=docs/figures/app.png), with the gains check of the
    settings shown (never one of earlier settings)."""
    load(page, "preset fast")
    text = wait_text(page, "gains_check", "slowest time constant")
    assert f"margin {margin_47(600, 600):.6g} N" in text                # 717.804 N by hand
    wait_text(page, "robustness_strip", "RMS position")
    png = page.screenshot(full_page=True, timeout=WAIT_MS)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    target = os.environ.get("ODIN_APP_SCREENSHOT")
    if target:
        pathlib.Path(target).write_bytes(png)


@browser_test
def test_export_reproduces_the_displayed_run(page, server, tmp_path):
    """Settings with every kind of change (a gain, state feedback, the sampled loop, sensor
    noise with a seed, a saturation), exported, run by `odin sim --scenario`: the numbers the
    page shows, exactly."""
    load(page, "preset fast")
    set_model(page, "gain_k3", "value", 5.3)
    set_model(page, "feedback", "active", 1)
    set_model(page, "sampled", "active", True)
    set_model(page, "sample_time", "value", 0.02)
    set_model(page, "dep_sensors.sigma_x", "value", "0.05")
    set_model(page, "dep_sensors.seed", "value", "7")
    set_model(page, "dep_actuators.tau_u_max", "value", "2500")
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('status').text"
                           ".includes('ran') && Bokeh.documents[0].get_model_by_name('status')"
                           ".text.includes('sampled-data')", timeout=WAIT_MS)
    time.sleep(1.0)
    set_model(page, "export_name", "value", "reproduce")
    page.locator(".bk-btn", has_text="export scenario TOML").click(timeout=WAIT_MS)
    wait_text(page, "export_status", "reproduce.toml")
    path = server.folder / "reproduce.toml"
    s = scenario.load(path)
    assert (s.gains.k3, s.solver.feedback, s.controller.sample_time, s.sensors.sigma_x,
            s.sensors.seed, s.actuators.tau_u_max) == (5.3, "state", 0.02, 0.05, 7, 2500.0)
    shown = {c: data(page, c) for c in ("t", "x", "y", "tau_u", "tau_r", "W")}
    out = tmp_path / "sim"
    r = subprocess.run([sys.executable, "-m", "odin", "sim", "--scenario", str(path),
                        "--no-plot", "--out", str(out)], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    z = np.load(out / "timeseries.npz")
    for c in ("t", "x", "y", "tau_u", "tau_r", "W"):
        np.testing.assert_array_equal(shown[c], z[c], err_msg=c)
    page.locator(".bk-btn", has_text="export figure PNG").click(timeout=WAIT_MS)
    wait_text(page, "export_status", "reproduce.png")
    assert (server.folder / "reproduce.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    load(page, "preset paper")


@browser_test
def test_a_mission_on_the_page(page):
    """A lawnmower from the mission box: the path plot shows its waypoints and the page's
    line on the mission; the shipped survey comes with its own mission; 'none' clears it."""
    load(page, "preset fast")
    set_model(page, "mission_lawnmower.length", "value", "100")
    set_model(page, "mission_lawnmower.width", "value", "40")
    set_model(page, "mission_kind", "value", "lawnmower")
    wait_text(page, "mission_note", "6 waypoints")
    wx = np.array(page.evaluate("() => Array.from(Bokeh.documents[0].get_model_by_name("
                                "'waypoints').data.wx)"))
    assert wx.tolist() == [0, 100, 100, 0, 0, 100]
    assert "ran " in model(page, "status", "text") and page.errors == []
    set_model(page, "mission_kind", "value", "none")
    wait_text(page, "mission_note", "mission: none")
    assert page.evaluate("() => Bokeh.documents[0].get_model_by_name('waypoints')"
                         ".data.wx.length") == 0
    set_model(page, "source", "value", "shipped survey")
    wait_text(page, "mission_note", "12 waypoints")
    assert model(page, "mission_kind", "value") == "the scenario's"
    load(page, "preset paper")


@browser_test
def test_export_after_a_refused_mission_is_the_run_shown(page, server):
    """A mission runs, then a field is made bad (not run): the export is still the run on
    the screen, its mission included; a file's mission edited on disk is read again."""
    load(page, "preset fast")
    set_model(page, "mission_lawnmower.length", "value", "100")
    set_model(page, "mission_lawnmower.width", "value", "40")
    set_model(page, "mission_lawnmower.spacing", "value", "20")
    set_model(page, "mission_kind", "value", "lawnmower")
    wait_text(page, "mission_note", "6 waypoints")
    set_model(page, "mission_lawnmower.spacing", "value", "-5")
    wait_text(page, "status", "spacing must be a positive number")
    set_model(page, "export_name", "value", "shown")
    page.locator(".bk-btn", has_text="export scenario TOML").click(timeout=WAIT_MS)
    wait_text(page, "export_status", "shown.toml")
    exported = tomllib.loads((server.folder / "shown.toml").read_text())
    assert exported["mission"]["pattern"]["spacing"] == 20
    set_model(page, "mission_kind", "value", "none")
    wait_text(page, "mission_note", "mission: none")
    f = server.folder / "edited.toml"
    f.write_text('preset = "fast"\n[mission]\nwaypoints = [[0, 0], [80, 0]]\n')
    page.locator(".bk-btn", has_text="rescan folder").click(timeout=WAIT_MS)
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('source').options"
                           ".includes('file edited.toml')", timeout=WAIT_MS)
    set_model(page, "source", "value", "file edited.toml")
    wait_text(page, "mission_note", "2 waypoints")
    f.write_text('preset = "fast"\n[mission]\nwaypoints = [[0, 0], [80, 0], [80, 40]]\n')
    load(page, "preset paper")
    set_model(page, "source", "value", "file edited.toml")
    wait_text(page, "mission_note", "3 waypoints")
    load(page, "preset paper")


@browser_test
def test_a_scenario_with_a_mission_from_the_command_line(page, tmp_path):
    """odin app --scenario survey: the page starts on the survey with its own mission (a
    second server, opened in a new tab of the suite's browser)."""
    run = app.Running(tmp_path / "f", "--scenario", "survey", timeout=180)
    try:
        pg = page.context.new_page()
        try:
            pg.set_default_timeout(WAIT_MS)
            pg.goto(run.url, timeout=WAIT_MS)
            wait_run(pg, 1)
            wait_text(pg, "mission_note", "12 waypoints")
            wait_text(pg, "status", "ran 366.08 s")
            assert model(pg, "source", "value").startswith("command line")
            assert model(pg, "mission_kind", "value") == "the scenario's"
        finally:
            pg.close()
    finally:
        run.interrupt()


@browser_test
def test_a_failed_run_shows_its_error(page, server):
    """A scenario file in the folder whose run the integrator cannot finish (CVODES with
    max_num_steps = 3): the page shows the integrator's message and draws what was computed
    up to the failure."""
    (server.folder / "failing.toml").write_text(
        'preset = "fast"\n[solver]\nintegrator = "cvodes"\nmax_num_steps = 3\n')
    page.locator(".bk-btn", has_text="rescan folder").click(timeout=WAIT_MS)
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('source').options"
                           ".includes('file failing.toml')", timeout=WAIT_MS)
    set_model(page, "source", "value", "file failing.toml")
    status = wait_text(page, "status", "the run failed")
    assert "CVODES failed after t =" in status and "CV_TOO_MUCH_WORK" in status
    t = data(page, "t")
    assert 0 < len(t) < 1201 and t[-1] < 60
    load(page, "preset paper")


@browser_test
def test_hostile_changes_from_the_page(page, server):
    """Values no widget would send, set on the page's models directly: each is refused with
    a message on the page, nothing outside the folder is touched, the page keeps working."""
    cases = [("source", "value", "file ../../../etc/passwd", "not one the page offers"),
             ("gain_k21", "value", float("nan"), "gains.k21 must be finite"),
             ("gain_k21", "value", 1.0, "ran 60 s"),
             ("dep_sensors.sigma_x", "value", "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[", "not run"),
             ("dep_sensors.sigma_x", "value", "-1", "sensors.sigma_x must be"),
             ("feedback", "active", 7, "no such choice"),
             ("plant", "value", "submarine", "must be one of"),
             ("plant", "value", "reduced", None),
             ("dep_sensors.sigma_x", "value", "0.0", None),
             ("sampled", "active", True, None),
             ("sample_time", "value", 1e-9, "the page runs at most")]
    for name, attr, value, needle in cases:
        set_model(page, name, attr, value)
        if needle is not None:
            status = wait_text(page, "status", needle.replace(">", "&gt;"))
            assert needle in status.replace("&gt;", ">"), (name, value, status)
    # a typed text is shown as typed, never typeset as TeX (nor run as HTML)
    set_model(page, "dep_sensors.sigma_x", "value", "$$x^2$$")
    wait_text(page, "status", "must be a number")
    page.get_by_text("got '$$x^2$$'").first.wait_for(state="visible", timeout=WAIT_MS)
    assert page.locator("mjx-container").count() == 0
    set_model(page, "dep_sensors.sigma_x", "value", "0.0")
    set_model(page, "export_name", "value", "../outside")
    page.locator(".bk-btn", has_text="export scenario TOML").click(timeout=WAIT_MS)
    wait_text(page, "export_status", "refused")
    assert not (server.folder.parent / "outside.toml").exists()
    # back to sane settings: the page runs again
    load(page, "preset paper")
    assert _alive(server.url) and server.proc.poll() is None


def _children(pid):
    """{pid: nice} of the processes whose parent is ``pid`` (from /proc)."""
    out = {}
    for d in pathlib.Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                f = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(f[1]) == pid:
                out[int(d.name)] = int(f[16])
    return out


def test_slots_of_closed_pages_are_reused():
    """Each open page holds its own slot of generations in the worker; a closed page's slot is
    handed out again (a counter alone wraps after SLOTS pages and two open pages would then
    cancel each other's checks), and a job of older settings is skipped as stale."""
    bg = app.Background.__new__(app.Background)     # the bookkeeping only: no worker
    bg._lock, bg._free, bg._slots = __import__("threading").Lock(), [], iter(range(1 << 62))
    bg.gens = [0] * app.Background.SLOTS
    a, b = bg.slot(), bg.slot()
    assert a != b
    bg.release(a)
    assert bg.slot() == a
    for _ in range(app.Background.SLOTS):          # open, close, open, ...: never wraps
        s = bg.slot()
        bg.release(s)
    assert bg.slot() not in (a, b)
    old, app._GENS = app._GENS, bg.gens
    try:
        bg.current(b, 5)
        assert app._stale(b, 4) and not app._stale(b, 5)
        assert app.background_check(b, 4, None) is None
    finally:
        app._GENS = old


@pytest.mark.slow
@pytest.mark.skipif(not pathlib.Path("/proc/self/stat").exists(), reason="needs /proc")
def test_the_worker_is_low_priority_and_ends_with_the_server(tmp_path):
    """The gains check and the strip run in a worker process at nice 19 (odin.app.Background),
    and a server killed outright (no chance to stop its worker) leaves no worker behind."""
    running = app.Running(tmp_path / "folder", timeout=120)
    try:
        assert _alive(running.url)
        deadline = time.monotonic() + 30
        while 19 not in (kids := _children(running.proc.pid)).values() and \
                time.monotonic() < deadline:
            time.sleep(0.2)
        worker = [p for p, nice in kids.items() if nice == 19]
        assert len(worker) == 1, kids
    finally:
        running.close()                      # SIGKILL
    deadline = time.monotonic() + 10
    while pathlib.Path(f"/proc/{worker[0]}").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not pathlib.Path(f"/proc/{worker[0]}").exists()


@pytest.mark.slow
def test_ctrl_c_stops_with_one_line(server):
    """Last in this file: Ctrl-C ends the shared server (exit 130, one line on stderr). Over
    the whole life of the server, hostile messages included, no traceback was printed: the
    server's lines start with 'odin app: ' (those of CVODES itself, 'At t = ...', as in
    odin sim, aside)."""
    assert _alive(server.url)
    rc, err = server.interrupt()
    assert rc == 130
    assert err.strip().splitlines() == [
        f"interrupted: the page stopped; exports in {server.folder} are kept"]
    everything = "".join(server.stderr_lines)
    assert "Traceback" not in everything and 'File "' not in everything, everything[-2000:]
    # and the runtime's own one-line notice of a first compilation (a fresh cache)
    assert all(line.startswith(("odin app: ", "interrupted: ", "At t = ",
                                "compiling generated C once, cached in "))
               for line in everything.splitlines()), everything[-2000:]
