"""The runtime's architecture, kept: the layers of .importlinter (commands -> analysis ->
simulation -> generated-code loading -> errors and parameters) hold with no import cycle, and
no module uses another module's private names (a name with a leading underscore)."""
import ast
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
ODIN = ROOT / "odin"


def _lint_imports(config):
    exe = shutil.which("lint-imports", path=str(pathlib.Path(sys.executable).parent))
    if exe is None:
        pytest.skip("import-linter is not installed (pip install -e '.[test]')")
    return subprocess.run([exe, str(config), "--no-cache"], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


def test_the_layers_hold():
    out = _lint_imports(ROOT / ".importlinter")
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert "0 broken" in out.stdout


def test_the_contract_can_break(tmp_path):
    """The same check with the bottom two layers swapped must fail (params imports errors)."""
    text = (ROOT / ".importlinter").read_text()
    swapped = text.replace("    odin.params\n    odin.errors\n", "    odin.errors\n    odin.params\n")
    assert swapped != text
    cfg = tmp_path / "swapped.ini"
    cfg.write_text(swapped)
    out = _lint_imports(cfg)
    assert out.returncode != 0 and "BROKEN" in out.stdout.upper(), out.stdout[-2000:]


def _private_uses(path, modules):
    """(line, text) of every use of another odin module's private name in ``path``:
    ``module._name`` for a module imported from odin, or ``from .module import _name``."""
    tree = ast.parse(path.read_text())
    imported = set()
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith(
                "odin")):
            for a in node.names:
                if node.module in (None, "") or node.module == "odin":
                    imported.add(a.asname or a.name)
                elif a.name.startswith("_") and not a.name.startswith("__"):
                    found.append((node.lineno, f"from {node.module} import {a.name}"))
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in imported and node.value.id in modules
                and node.attr.startswith("_") and not node.attr.startswith("__")):
            found.append((node.lineno, f"{node.value.id}.{node.attr}"))
    return found


def test_no_private_names_across_modules():
    modules = {p.stem for p in ODIN.glob("*.py")}
    bad = [f"{p.relative_to(ROOT)}:{ln}: {what}" for p in sorted(ODIN.rglob("*.py"))
           for ln, what in _private_uses(p, modules)]
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_the_private_name_scan_sees_one(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from . import core, sampled\nfrom .sampled import _x\ncore._finish(1)\n"
                 "sampled.run()\n")
    assert _private_uses(f, {"core", "sampled"}) == [(2, "from sampled import _x"),
                                                     (3, "core._finish")]
