"""Latency of the design page (odin app), measured in the browser: from a gain slider's change
to the redrawn plots, for the default 60-s run (the paper's preset, output feedback).

Starts `odin app` (the real command line) and Debian's headless Chromium (Playwright), then
moves the k21 slider. The page's own hook (odin.app.JS_INPUT, JS_RENDERED) timestamps the
slider's change in the browser (performance.now() when the value changes) and the frame after
the plots' data changed (two animation frames: the one Bokeh paints in, and the next), so the
time covers the websocket both ways, the server's re-simulation and the browser's redraw.

  step: one change, wait for its redraw, 0.1 s pause, repeated
  drag: a change every 30 ms for a few seconds, as a hand drags; changes that arrive while a
        run is in flight coalesce, and each redraw is timed from the earliest change it
        answers

Prints the percentiles and the load of the machine (os.getloadavg) before and after.
Needs the extra app and /usr/bin/chromium. `make bench` runs it.

    python bench/app_latency.py [--n 100] [--drag-seconds 4] [--screenshot FILE]
"""
from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from odin import app  # noqa: E402


def pct(v):
    v = np.asarray(v, float)
    return (f"n = {len(v):4d}   p50 {np.percentile(v, 50):6.1f} ms   p95 "
            f"{np.percentile(v, 95):6.1f} ms   max {v.max():6.1f} ms")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100, help="step changes (default 100)")
    ap.add_argument("--warmup", type=int, default=15,
                    help="changes not counted (default 15: the browser compiles its code)")
    ap.add_argument("--drag-seconds", type=float, default=4.0,
                    help="length of the drag (default 4 s; 0: no drag)")
    ap.add_argument("--screenshot", type=pathlib.Path, default=None,
                    help="also write a screenshot of the page (fast preset) to this file")
    a = ap.parse_args(argv)
    missing = app.browser_missing()
    if missing:
        print(f"app latency: skipped ({missing})")
        return 0
    from playwright.sync_api import sync_playwright
    work = pathlib.Path(tempfile.mkdtemp(prefix="odin-app-bench-"))
    load0 = os.getloadavg()
    server = app.Running(work / "folder", timeout=300)
    try:
        with sync_playwright() as p:
            ctx = app.launch_browser(p, work / "chromium")
            try:
                page = ctx.new_page()
                page.set_default_timeout(60_000)
                page.goto(server.url, timeout=60_000)
                page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                                       "Bokeh.documents[0].get_model_by_name('run')"
                                       ".data.t.length > 0", timeout=60_000)
                cdp = ctx.new_cdp_session(page)
                cdp.send("Performance.enable")
                step, arrive, server_ms, server_cpu, browser_cpu = measure_steps(
                    page, cdp, a.warmup, a.n)
                drag = measure_drag(page, a.drag_seconds) if a.drag_seconds > 0 else []
                if a.screenshot:
                    shoot(page, a.screenshot)
            finally:
                ctx.close()
    finally:
        server.close()
    load1 = os.getloadavg()
    print("odin app latency, slider change to redrawn plots, measured in the browser "
          "(default 60-s run, 1201 samples)")
    print(f"  step: {pct(step)}")
    print(f"  step, change to the run's columns in the browser (websocket both ways, the "
          f"server): {pct(arrive)}")
    if drag:
        print(f"  drag: {pct(drag)}")
    print(f"  server's update (validation, conditions, simulation, columns), wall: "
          f"{pct(server_ms)}")
    print(f"  server's update, CPU time of its thread: {pct(server_cpu)}")
    print(f"  browser's renderer, CPU time per change: main thread {browser_cpu[0]:.1f} ms, "
          f"whole process {browser_cpu[1]:.1f} ms")
    print(f"  load average (1 min) before {load0[0]:.2f}, after {load1[0]:.2f} on "
          f"{os.cpu_count()} cores")
    return 0


def _samples(page):
    return page.evaluate("() => window.odin_latency ? window.odin_latency.samples.length : 0")


def _cpu_seconds(cdp):
    """CPU time (s) of the page's renderer: its main thread, and the whole process (the
    compositor and raster threads too)."""
    m = {x["name"]: x["value"] for x in cdp.send("Performance.getMetrics")["metrics"]}
    return np.array([m["ThreadTime"], m["ProcessTime"]])


def measure_steps(page, cdp, warmup, n):
    import re
    values = [2.0 + (k % 40) for k in range(warmup + n)]     # k21, the paper's preset
    out, arrive, server, cpu = [], [], [], []
    task = np.zeros(2)
    for k, v in enumerate(values):
        t_task = _cpu_seconds(cdp)
        before = _samples(page)
        page.evaluate(f"() => {{ Bokeh.documents[0].get_model_by_name('gain_k21').value = "
                      f"{v!r}; }}")
        page.wait_for_function(f"() => window.odin_latency.samples.length > {before}",
                               polling=50, timeout=60_000)
        if k >= warmup:
            task += _cpu_seconds(cdp) - t_task
            out.append(page.evaluate("() => window.odin_latency.samples.slice(-1)[0]"))
            arrive.append(page.evaluate("() => window.odin_latency.arrive.slice(-1)[0]"))
            m = re.search(r"in ([0-9.]+) ms on the server \(([0-9.]+) ms CPU\)",
                          page.evaluate("() => Bokeh.documents[0].get_model_by_name("
                                        "'status').text"))
            if m:
                server.append(float(m.group(1)))
                cpu.append(float(m.group(2)))
        time.sleep(0.1)
    return out, arrive, server, cpu, task / n * 1e3


def measure_drag(page, seconds):
    page.evaluate("() => { window.odin_latency.t0 = null; }")
    before = _samples(page)
    page.evaluate(f"""() => new Promise(done => {{
        const s = Bokeh.documents[0].get_model_by_name('gain_k21');
        const t_end = performance.now() + {seconds * 1000};
        let v = 50;
        const tick = () => {{
            v = v >= 150 ? 50 : v + 1;
            s.value = v;
            if (performance.now() < t_end) {{ setTimeout(tick, 30); }} else {{ done(); }}
        }};
        tick();
    }})""")
    page.wait_for_function("() => window.odin_latency.t0 === null", timeout=60_000)
    return page.evaluate(f"() => window.odin_latency.samples.slice({before})")


def shoot(page, path):
    page.evaluate("() => { Bokeh.documents[0].get_model_by_name('source').value = "
                  "'preset fast'; }")
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('gains_check').text"
                           ".includes('slowest time constant') && Bokeh.documents[0]"
                           ".get_model_by_name('gain_k21').value == 600", timeout=60_000)
    time.sleep(1.0)
    page.screenshot(path=str(path), full_page=True, timeout=60_000)
    print(f"  wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
