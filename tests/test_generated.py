"""generated/ is exactly what `make derive` writes, and the runtime never imports SymPy."""
import difflib
import os
import pathlib
import subprocess
import sys

import pytest

from derive import casadi_emit

ROOT = pathlib.Path(__file__).resolve().parent.parent


SEEDS = ("1", "4242")


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    """`python -m derive` into two fresh folders, under two hash seeds, run in parallel."""
    base = tmp_path_factory.mktemp("regen")
    procs = [(seed, subprocess.Popen([sys.executable, "-m", "derive", str(base / seed)],
                                     cwd=ROOT, env={**os.environ, "PYTHONHASHSEED": seed},
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT))
             for seed in SEEDS]
    for seed, p in procs:
        out, _ = p.communicate()
        assert p.returncode == 0, out.decode()
    return {seed: base / seed for seed in SEEDS}


def _files(d):
    return {p.relative_to(d): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_regeneration_matches_committed(regenerated):
    committed = _files(ROOT / "generated")
    new = _files(regenerated[SEEDS[0]])
    assert sorted(new) == sorted(committed), (
        f"file lists differ: only regenerated {set(new) - set(committed)}, "
        f"only committed {set(committed) - set(new)}")
    for rel, b in new.items():
        a = committed[rel]
        if a != b:
            diff = difflib.unified_diff(a.decode(errors="replace").splitlines(),
                                        b.decode(errors="replace").splitlines(),
                                        f"committed/{rel}", f"regenerated/{rel}", lineterm="",
                                        n=1)
            pytest.fail(f"generated/{rel} differs from `make derive` output; run `make derive` "
                        "and commit:\n" + "\n".join(list(diff)[:60]))


def test_regeneration_is_deterministic_across_hash_seeds(regenerated):
    assert _files(regenerated[SEEDS[0]]) == _files(regenerated[SEEDS[1]])


def test_headers():
    for p in (ROOT / "generated").rglob("*"):
        if not p.is_file():
            continue
        head = p.read_text()[:400]
        assert "do not edit" in head and "make derive" in head and "derive/emit.py" in head, p
        assert str(ROOT) not in p.read_text()


def test_odin_does_not_import_sympy():
    code = ("import sys, odin, odin.sim, odin.core, odin.loader, odin.scenario, odin.plots, "
            "odin.output, odin.gains, odin.lyapunov, odin.montecarlo; "
            "from odin import core, params; "
            "core.simulate(params.paper(t_final=1.0)); "
            "print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("node", ["Piecewise", "Max", "sign", "Heaviside", "floor"])
def test_converter_rejects_unmapped_nodes(node):
    import casadi as ca
    import sympy as sp
    x = sp.Symbol("x", real=True)
    expr = {"Piecewise": sp.Piecewise((x, x > 0), (0, True)), "Max": sp.Max(x, 1 + x**2 / 9),
            "sign": sp.sign(x), "Heaviside": sp.Heaviside(x), "floor": sp.floor(x)}[node]
    with pytest.raises(casadi_emit.UnsupportedNode, match=node):
        casadi_emit.to_sx([expr + 1], {x: ca.SX.sym("x")})
