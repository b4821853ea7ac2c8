"""Runtime plumbing: backends, the compile cache key, the parameters at a switch sample, and that
every element of every parameter vector reaches the function it names (and nothing else)."""
import dataclasses
import hashlib
import json
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import RTOL_BACKENDS, RTOL_REFERENCE
from odin import core, loader, params
from reference import functions, lyapunov, observers
from reference import points as pts

PERTURB = 1e-3             # relative perturbation of one parameter in the dependency test
# an output counts as changed when it moves by more than this, relative to its value: above
# the rounding of outputs that cancel exactly (l (20) does not depend on beta_r1: the two
# beta_r1 terms of -2 beta L_f V cancel, yet the double evaluation moves by some 1e-15)
CHANGED = 1e-9


def _args(lib, fname, values):
    return [[float(values[n]) for n in names]
            for _, names in lib.entry["functions"][fname]["inputs"]]


def _flat(outs):
    return np.concatenate([np.array(o, dtype=float).ravel() for o in outs])


def _point(rng):
    """Parameters and a state with every observer argument of sigma within (-1, 1), so no
    estimate is saturated to the last bit and a parameter's effect shows in double precision."""
    v = {**pts.parameters(rng), **pts.state(rng)}
    v.update(tau_u=rng.normal(0, 1000), tau_r=rng.normal(0, 50), t=0.0)
    sf = observers.centre_sf(v, [v[n] for n in lyapunov.PLANT])
    of = observers.centre_of(v, [v[n] for n in lyapunov.PLANT[:3]],
                             [v[n] for n in lyapunov.OBS["of"]])
    for n, c in zip(lyapunov.OBS["sf"], sf):
        v[n + "@sf"] = float(c) + rng.uniform(-0.5, 0.5)
    for n, c in zip(lyapunov.OBS["of"], of):
        v[n + "@of"] = float(c) + (rng.uniform(-0.5, 0.5) if n.startswith("xi") else 0.0)
    return v


def _for_mode(v, fname):
    """The point with the observer states of fname's mode."""
    mode = fname[-2:] if fname[-3] == "_" and fname[-2:] in ("sf", "of") else "of"
    out = {k: x for k, x in v.items() if "@" not in k}
    out.update({k.split("@")[0]: x for k, x in v.items() if k.endswith("@" + mode)})
    return out


# ---------------------------------------------------------------- backends

@pytest.mark.parametrize("sigma", ["tanh", "algebraic"])
def test_backend_is_what_was_asked(sigma, rng):
    """A library built with backend X reports X and runs X: the serialized functions are
    deserialized CasADi functions (not casadi.external), the compiled ones are external, and
    they agree with each other and with the reference."""
    comp = loader.library(sigma, "compiled")
    ser = loader.library(sigma, "serialized")
    assert comp.backend == "compiled" and comp.path is not None and comp.path.is_file()
    assert ser.backend == "serialized" and ser.path is None
    assert loader.library(sigma, "auto").backend == "compiled"   # a compiler is present here
    v = _point(rng)
    for fname in functions.NAMES:
        fc, fs = comp.function(fname), ser.function(fname)
        assert fc.class_name() == "External", (fname, fc.class_name())
        assert fs.class_name() != "External", (fname, fs.class_name())
        w = _for_mode(v, fname)
        c = _flat(fc.call(_args(comp, fname, w)))
        s = _flat(fs.call(_args(ser, fname, w)))
        ref = _flat([[float(z) for z in o] for o in functions.evaluate(fname, sigma, w).values()])
        assert np.all(np.abs(c - s) <= RTOL_BACKENDS * np.abs(c) + 1e-300 * (c == 0)), fname
        assert np.all(np.abs(s - ref) <= RTOL_REFERENCE * np.abs(ref)), fname


# ---------------------------------------------------------------- compile cache key

def _fake_compiler(tmp_path):
    """A 'cc' that logs each call and writes a stand-in library (ELF magic, no code): enough for
    the cache, which only checks the magic, size and hash, and never loaded."""
    d = tmp_path / "bin"
    d.mkdir()
    cc = d / "cc"
    log = tmp_path / "cc.log"
    cc.write_text(f"#!{sys.executable}\nimport sys\nopen({str(log)!r}, 'a').write(' '.join("
                  "sys.argv[1:]) + '\\n')\nout = sys.argv[sys.argv.index('-o') + 1]\n"
                  "open(out, 'wb').write(b'\\x7fELF' + bytes(60))\n")
    cc.chmod(0o755)
    return str(cc), log


def test_cache_key_follows_source_and_flags(monkeypatch, tmp_path):
    gen = tmp_path / "generated"
    (gen / "tanh").mkdir(parents=True)
    shutil.copy(loader.generated_dir() / "manifest.json", gen / "manifest.json")
    src_name = loader.manifest()["saturations"]["tanh"]["sources"][0]
    src = gen / "tanh" / src_name
    shutil.copy(loader.generated_dir() / "tanh" / src_name, src)
    monkeypatch.setenv("ODIN_GENERATED", str(gen))
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path / "cache"))
    # the copied manifest, whose source hash follows the edit below as `make derive` would
    m = json.loads((gen / "manifest.json").read_text())
    monkeypatch.setattr(loader, "manifest", lambda: m)
    cc, log = _fake_compiler(tmp_path)

    def calls():
        return len(log.read_text().splitlines()) if log.exists() else 0

    a = loader.compile_library("tanh", cc)
    assert calls() == 1 and a.is_file()
    assert loader.compile_library("tanh", cc) == a and calls() == 1   # cached: not rebuilt
    src.write_bytes(src.read_bytes() + b"\n/* one changed byte of source */\n")
    m["saturations"]["tanh"].setdefault("sources_sha256", {})[src_name] = \
        hashlib.sha256(src.read_bytes()).hexdigest()
    b = loader.compile_library("tanh", cc)
    assert b != a and calls() == 2, "a changed C source must change the cache key"
    monkeypatch.setattr(loader, "CFLAGS", ("-O1",) + tuple(loader.CFLAGS[1:]))
    c = loader.compile_library("tanh", cc)
    assert c not in (a, b) and calls() == 3, "changed flags must change the cache key"
    assert "-O1" in log.read_text().splitlines()[-1]


def test_a_compiler_refusing_the_inlining_option_gets_the_portable_build(monkeypatch, tmp_path):
    """A compiler that rejects -fno-semantic-interposition (saying so, as gcc and clang do)
    still builds the generated code, with loader.PORTABLE, and the refusal is remembered: the
    next build (another process) does not ask again. The default build has the option, and
    every generated function of it, the Jacobians too, gives the same bits as the portable
    build's at random inputs (inlining CasADi's helpers changes where a product is computed,
    not the product). A compiler that fails for another reason fails once, with its error."""
    import casadi as ca
    real = loader.find_compiler()
    log = tmp_path / "calls"

    def fake(name, says):
        cc = tmp_path / name
        cc.write_text(f"#!/bin/sh\necho \"$@\" >> {log}\nfor a in \"$@\"; do\n"
                      "  if [ \"$a\" = -fno-semantic-interposition ]; then\n"
                      f"    echo \"{says}\" >&2; exit 1\n  fi\ndone\nexec {real} \"$@\"\n")
        cc.chmod(0o755)
        return str(cc)

    def built(compiler, cache):
        path = loader.compile_library("tanh", compiler, tmp_path / cache)
        return path, json.loads(path.with_name(path.name + ".json").read_text())["command"]

    refusing = fake("cc", "cc: error: unrecognized command-line option "
                          "'-fno-semantic-interposition'")
    portable, cmd_p = built(refusing, "a")
    assert len(log.read_text().splitlines()) == 2          # refused, then PORTABLE
    assert built(refusing, "a")[0] == portable
    assert len(log.read_text().splitlines()) == 2, "the refusal is asked again"
    default, cmd_d = built(real, "b")
    assert cmd_p.split()[1:] == list(loader.PORTABLE)
    assert cmd_d.split()[1:] == list(loader.CFLAGS)
    assert "-fno-semantic-interposition" in cmd_d
    broken = fake("gcc", "cc1: internal compiler error: Segmentation fault")
    log.unlink()
    with pytest.raises(loader.CompileError, match="internal compiler error") as e:
        loader.compile_library("tanh", broken, tmp_path / "c")
    assert "-fno-semantic-interposition" in str(e.value)          # the first command's error
    assert len(log.read_text().splitlines()) == 1
    rng = np.random.default_rng(7)
    names = sorted(loader.manifest()["saturations"]["tanh"]["functions"])
    names += [f"jac_{n}" for n in names]
    compared = 0
    for name in names:
        try:
            a, b = ca.external(name, str(portable)), ca.external(name, str(default))
        except RuntimeError:        # not every function has an exported Jacobian
            continue
        compared += 1
        for _ in range(20):
            ins = [rng.normal(0, 3, a.size_in(i)) for i in range(a.n_in())]
            for oa, ob in zip(a.call(ins), b.call(ins)):
                bits_a, bits_b = (np.array(o, dtype=float).view(np.uint64) for o in (oa, ob))
                np.testing.assert_array_equal(bits_a, bits_b, err_msg=name)
    assert compared == 26


# ---------------------------------------------------------------- switch samples

def test_diagnostics_at_a_switch_use_the_segment_that_ends_there():
    """tau_rd steps at 2 s and tau_ud's command at 1 s: the diagnostics and cost rows at the
    switch samples are those of the earlier segment's parameters (tau_rd enters tau_r* through
    (64) and V_Sigma' through r_d'), and differ from the later segment's by far more than the
    tolerance."""
    s = params.fast(t_final=3.0, dt=0.5, feedback="output").replace(
        reference={"tau_rd_steps": ((0.0, 0.0), (2.0, 8.0)),
                   "tau_ud_steps": ((1.0, 2000.0),)})
    r = core.simulate(s)
    base = {**s.named_values(), "omega_ud": s.reference.omega_ud}
    for t_sw, before, after in ((2.0, {"tau_rd": 0.0, "tau_ud_cmd": 2000.0},
                                 {"tau_rd": 8.0, "tau_ud_cmd": 2000.0}),
                                (1.0, {"tau_rd": 0.0, "tau_ud_cmd": 1875.0},
                                 {"tau_rd": 0.0, "tau_ud_cmd": 2000.0})):
        k = int(np.flatnonzero(r.t == t_sw)[0])
        x = dict(zip(r.state_names, r.x[k]))
        got = {"tau_r": r.series("tau", "tau_r"),
               "V_Sigma_dot": r.series("cost", "V_Sigma_dot")}
        want = {}
        for label, seg in (("before", before), ("after", after)):
            d = functions.evaluate("diagnostics_of", "tanh", {**base, **x, **seg})
            c = functions.evaluate("cost_of", "tanh", {**base, **x, **seg})
            want[label] = {"tau_r": float(d["tau"][1]), "V_Sigma_dot": float(c["cost"][1])}
        for name in ("tau_r", "V_Sigma_dot"):
            g, wb, wa = got[name][k], want["before"][name], want["after"][name]
            if wb != wa:
                assert abs(wa - wb) > 1e3 * RTOL_REFERENCE * abs(wb), (t_sw, name)
            assert abs(g - wb) <= RTOL_REFERENCE * abs(wb), (t_sw, name, g, wb, wa)


# ---------------------------------------------------------------- parameter reach

def _scenario_fields(s):
    """(group, field, element name) for every scalar parameter a run puts into p."""
    out = []
    for g in ("vehicle", "bounds", "gains", "weights", "loads"):
        for f in dataclasses.fields(getattr(s, g)):
            out.append((g, f.name, f.name))
    out.append(("reference", "omega_ud", "omega_ud"))
    return out


@pytest.mark.parametrize("fname", ["ode_sf", "ode_of"])
def test_every_scenario_field_reaches_its_element(lib, fname):
    """core.parameter_vector: changing one scenario field changes exactly the element of that
    name; the segment's command and tau_rd land in theirs."""
    s = params.fast()
    names = lib.names(fname, "inputs", "p")
    p0 = core.parameter_vector(lib, fname, s, 1900.0, 3.0)
    assert p0[names.index("tau_ud_cmd")] == 1900.0 and p0[names.index("tau_rd")] == 3.0
    seen = {"tau_ud_cmd", "tau_rd"}
    for g, f, el in _scenario_fields(s):
        old = getattr(getattr(s, g), f)
        new = old * 1.37 + 0.11
        p1 = core.parameter_vector(lib, fname, s.replace(**{g: {f: new}}), 1900.0, 3.0)
        changed = [names[i] for i in np.flatnonzero(p1 != p0)]
        assert changed == [el], (g, f, changed)
        assert p1[names.index(el)] == pytest.approx(new, rel=1e-15)
        seen.add(el)
    assert seen == set(names), set(names) - seen


@pytest.mark.parametrize("fname", functions.NAMES)
def test_every_parameter_reaches_where_the_reference_says(lib, fname, rng):
    """Perturb each element of p (and env) alone: the output elements of the generated function
    that change are exactly those whose reference value changes (the pattern comes from the
    reference, not from the implementation), and they change by the reference's amount."""
    v = _for_mode(_point(rng), fname)
    F = lib.function(fname)
    inputs = lib.entry["functions"][fname]["inputs"]
    pnames = [n for arg, names in inputs if arg in ("p", "env") for n in names]
    outs = [f"{o}.{e}" for o, els in lib.entry["functions"][fname]["outputs"] for e in els]

    def gen(w):
        return _flat(F.call(_args(lib, fname, w)))

    def ref(w):
        return [z for o in functions.evaluate(fname, "tanh", w).values() for z in o]

    g0, r0 = gen(v), ref(v)
    reached = []
    for n in pnames:
        w = {**v, n: v[n] * (1 + PERTURB)}
        g1, r1 = gen(w), ref(w)
        expect = {i for i in range(len(outs)) if abs(r1[i] - r0[i]) > CHANGED * abs(r0[i])}
        got = set(np.flatnonzero(np.abs(g1 - g0) > CHANGED * np.abs(g0)).tolist())
        assert got == expect, (n, "extra:", [outs[i] for i in got - expect],
                               "missing:", [outs[i] for i in expect - got])
        for i in expect:
            dr, dg = float(r1[i] - r0[i]), g1[i] - g0[i]
            assert abs(dg - dr) <= 1e-5 * abs(dr) + RTOL_REFERENCE * abs(float(r0[i])), \
                (n, outs[i], dg, dr)
        if expect:
            reached.append(n)
    assert reached, f"no parameter reaches {fname}"


# ---------------------------------------------------------------- time and memory guards

TESTS = pathlib.Path(__file__).resolve().parent
ROOT = TESTS.parent


def _pytest_subprocess(tmp_path, body, *opts, memory_gb=None):
    """Run one throwaway test under this suite's guards (tests/conftest.py as a plugin, the
    project's pytest configuration) in a subprocess; returns (exit code, output)."""
    (tmp_path / "test_runaway.py").write_text(body)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), str(ROOT)])}
    if memory_gb is not None:
        env["ODIN_TEST_MEMORY_GB"] = str(memory_gb)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "conftest",
                           "-c", str(ROOT / "pyproject.toml"), "--rootdir", str(tmp_path),
                           "-p", "no:cacheprovider", *opts, str(tmp_path / "test_runaway.py")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    return proc.returncode, proc.stdout + proc.stderr


def test_time_guard_is_configured(pytestconfig):
    assert float(pytestconfig.getini("timeout")) > 0
    assert pytestconfig.pluginmanager.hasplugin("timeout"), "pytest-timeout is not installed"


def test_time_guard_stops_an_endless_loop(tmp_path):
    """A test that never ends is stopped by pytest-timeout and reported as failed."""
    code, out = _pytest_subprocess(tmp_path, "def test_endless():\n    while True:\n"
                                   "        pass\n", "--timeout=2")
    assert code != 0 and "Timeout" in out, out[-2000:]


def test_memory_guard_turns_runaway_allocation_into_a_failed_test(tmp_path):
    """A test whose array doubles without bound (as a diverging state would) gets MemoryError
    under the guard (capped at 1 GiB here so the demonstration stays light) and is reported as
    failed; the process lives and the run reports it."""
    body = ("import numpy as np\n\ndef test_allocates_forever():\n    n = 2**20\n"
            "    while True:\n        a = np.empty(n)\n        n *= 2\n")
    code, out = _pytest_subprocess(tmp_path, body, memory_gb=1)
    assert code == 1 and "MemoryError" in out and "1 failed" in out, out[-2000:]
