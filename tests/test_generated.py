"""generated/ is exactly what `make derive` writes, and the runtime never imports SymPy."""
import difflib
import pathlib
import subprocess
import sys

import pytest

from derive import casadi_emit, emit

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_regeneration_matches_committed(tmp_path):
    emit.main([str(tmp_path)])
    committed = ROOT / "generated"
    new = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    old = sorted(p.relative_to(committed) for p in committed.rglob("*") if p.is_file())
    assert new == old, f"file lists differ: only new {set(new) - set(old)}, " \
                       f"only committed {set(old) - set(new)}"
    for rel in new:
        a, b = (committed / rel).read_bytes(), (tmp_path / rel).read_bytes()
        if a != b:
            diff = difflib.unified_diff(a.decode(errors="replace").splitlines(),
                                        b.decode(errors="replace").splitlines(),
                                        f"committed/{rel}", f"regenerated/{rel}", lineterm="",
                                        n=1)
            pytest.fail(f"generated/{rel} differs from `make derive` output; run `make derive` "
                        "and commit:\n" + "\n".join(list(diff)[:60]))


def test_regeneration_is_deterministic_across_hash_seeds(tmp_path):
    outs = []
    for seed in ("1", "4242"):
        d = tmp_path / seed
        subprocess.run([sys.executable, "-m", "derive", str(d)], cwd=ROOT, check=True,
                       env={"PYTHONHASHSEED": seed, "PATH": "/usr/bin:/bin"})
        outs.append({p.relative_to(d): p.read_bytes() for p in d.rglob("*") if p.is_file()})
    assert outs[0] == outs[1]


def test_headers():
    for p in (ROOT / "generated").rglob("*"):
        if not p.is_file():
            continue
        head = p.read_text()[:400]
        assert "do not edit" in head and "make derive" in head and "derive/emit.py" in head, p
        assert str(ROOT) not in p.read_text()


def test_odin_does_not_import_sympy():
    code = ("import sys, odin, odin.sim, odin.core, odin.loader, odin.scenario, odin.plots, "
            "odin.output; from odin import core, params; "
            "core.simulate(params.section6(t_final=1.0)); "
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
