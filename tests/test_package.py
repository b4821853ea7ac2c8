"""The package people install: a wheel carries generated/ and scenarios/ and runs outside the
clone.

Builds the wheel with pip (its build isolation fetches the setuptools pyproject.toml asks for),
installs it into a fresh virtual environment and runs a short simulation from a folder outside
the clone. The fresh environment sees the packages of the interpreter running the tests (CasADi,
NumPy, ...) through a path file, whatever that interpreter is (a virtual environment whose base
Python has nothing but the standard library, as on a fresh machine, or a system Python), but
odin itself only from the wheel: the path file adds directories, it does not run their .pth
files, so an editable install of odin there stays invisible.
"""
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


# what .gitignore keeps out of a checkout, for a tree that is not one (a copy of the files)
_IGNORED = ("__pycache__", ".pytest_cache", "out", "build", "dist", ".venv-ci")


def _files(*git_args, folder=""):
    """The files git knows under ``folder`` (``git ls-files`` with ``git_args``), relative to
    the repository; outside a git checkout (a plain copy of the tree), every file below it but
    for the ignored folders and egg-info."""
    proc = subprocess.run(["git", "ls-files", *git_args, *([folder] if folder else [])],
                          cwd=ROOT, capture_output=True, text=True)
    if proc.returncode == 0 and (ROOT / ".git").exists():
        return proc.stdout.split()
    return [str(p.relative_to(ROOT)) for p in (ROOT / folder).rglob("*") if p.is_file()
            and not any(part in _IGNORED or part.endswith(".egg-info")
                        for part in p.relative_to(ROOT).parts)]


def _tracked(folder):
    """Every file git tracks under folder (relative to it): what the wheel must carry."""
    return {str(pathlib.Path(p).relative_to(folder)) for p in _files(folder=folder)}


def _site_dirs(python):
    """The purelib and platlib directories of an interpreter (sysconfig, asked in a subprocess)."""
    out = subprocess.run(
        [str(python), "-c", "import sysconfig; p = sysconfig.get_paths(); "
                            "print(p['purelib']); print(p['platlib'])"],
        capture_output=True, text=True, check=True).stdout.split()
    return list(dict.fromkeys(out))


def _see_packages_of_this_interpreter(py):
    """Make the environment of ``py`` import this interpreter's packages, after its own."""
    (own,) = _site_dirs(py)[:1]
    lines = [d for d in _site_dirs(sys.executable) if pathlib.Path(d).is_dir()]
    (pathlib.Path(own) / "outer_environment.pth").write_text("\n".join(lines) + "\n")


def _relative_links(markdown):
    """Targets of Markdown links and images that are not absolute URLs (they break on an
    index page, which has no folder to resolve them against)."""
    targets = re.findall(r"\]\(([^)\s]+)", markdown) + re.findall(r"<img[^>]*src=\"([^\"]+)", markdown)
    return [t for t in targets if not re.match(r"[a-z]+://", t)]


def test_long_description_renders_on_an_index_page():
    """The long description pyproject.toml names has no relative link or image, and says
    the license; the README (which has both) is not it."""
    text = (ROOT / "pyproject.toml").read_text()
    readme = tomllib.loads(text)["project"]["readme"]
    assert readme != "README.md"
    body = (ROOT / readme).read_text()
    assert _relative_links(body) == [], _relative_links(body)
    assert _relative_links("[a](docs/x.md) ![b](f.png) [c](https://example.org)") == \
        ["docs/x.md", "f.png"]   # the check itself finds them
    assert "BSD-3-Clause" in body and (ROOT / "LICENSE").read_text().startswith(
        "BSD 3-Clause License")


@pytest.mark.slow
def test_wheel_carries_data_and_runs_outside_the_clone(tmp_path):
    # build from a copy of the files git knows (tracked or not ignored): a build folder left
    # in the clone could smuggle stale files into the wheel
    src = tmp_path / "src"
    files = _files("--cached", "--others", "--exclude-standard")
    for f in files:
        if (ROOT / f).is_file():
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, src / f)
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q",
                    "-w", str(wheels)], check=True, capture_output=True)
    (whl,) = wheels.glob("odin_navigator-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    for folder in ("generated", "scenarios"):
        want = _tracked(folder)
        assert want, folder
        missing = sorted(f for f in want if f"odin/{folder}/{f}" not in names)
        assert not missing, f"the wheel lacks {folder}/: {missing}"
    # the index page: a free distribution name (the index's "odin" is another project), the
    # license, the authors, classifiers, and a long description without relative links
    (meta_name,) = [n for n in names if n.endswith(".dist-info/METADATA")]
    meta = zipfile.ZipFile(whl).read(meta_name).decode()
    head, _, body = meta.partition("\n\n")
    assert "\nName: odin-navigator\n" in head
    assert "\nAuthor: ODIN developers\n" in head
    assert "\nLicense-Expression: BSD-3-Clause\n" in head
    assert any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE")
               for n in names), "the wheel carries no LICENSE"
    assert "Description-Content-Type: text/markdown" in head
    assert body.strip() and _relative_links(body) == []

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    _see_packages_of_this_interpreter(py)
    # this interpreter's pip installs into the new environment (it has none of its own)
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                    "--no-deps", "--no-index", "--force-reinstall", str(whl)],
                   check=True, capture_output=True)
    work = tmp_path / "elsewhere"   # not the clone: nothing to find generated/ by accident
    work.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "ODIN_GENERATED", "VIRTUAL_ENV")}
    probe = subprocess.run(
        [str(py), "-c", "import odin, odin.loader as l; print(odin.__file__); "
                        "print(l.generated_dir()); print(l.package_data('scenarios'))"],
        cwd=work, env=env, capture_output=True, text=True, check=True).stdout.split("\n")
    site = str(venv.resolve())
    assert probe[0].startswith(site), f"odin imported from {probe[0]}, not the wheel"
    assert probe[1].startswith(site) and probe[1].endswith("odin/generated"), probe[1]
    assert probe[2].startswith(site) and probe[2].endswith("odin/scenarios"), probe[2]
    assert not str(ROOT) in "".join(probe)

    # the console script and the module entry point, both from the wheel
    for cmd, out in (([str(venv / "bin" / "odin"), "sim"], "a"),
                     ([str(py), "-m", "odin.sim"], "b")):
        p = subprocess.run(cmd + ["--t-final", "2", "--no-plot", "--out", out,
                                  "--scenario", "fast"],
                           cwd=work, env=env, capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        meta = json.loads((work / out / "metadata.json").read_text())
        assert meta["scenario"]["solver"]["t_final"] == 2.0
        assert meta["scenario"]["gains"]["k21"] == 600.0   # the packaged fast.toml was read
        assert (work / out / "timeseries.npz").is_file()


def test_another_casadi_uses_the_compiled_code(monkeypatch):
    """The serialized functions are read only by the CasADi that wrote them (manifest
    "casadi", the one exact requirement of the runtime, which pyproject.toml does not pin): with
    another CasADi the serialized backend gives way to the compiled code, with a one-line
    warning naming both versions; without a compiler it is a clear error instead."""
    import warnings

    import casadi
    from odin import loader

    wrote = loader.manifest()["casadi"]
    assert casadi.__version__ == wrote   # this environment: the serialized backend as usual
    assert loader.Library("tanh", "serialized").backend == "serialized"
    monkeypatch.setattr(casadi, "__version__", "3.6.0")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        lib = loader.Library("tanh", "serialized")
    assert lib.backend == "compiled" and lib.path is not None
    (msg,) = [str(x.message) for x in w if x.category is loader.CasadiVersionWarning]
    assert f"need CasADi {wrote}, installed is 3.6.0" in msg and "\n" not in msg
    # the compiled code it uses is the generated one: the same numbers as the serialized
    monkeypatch.setattr(casadi, "__version__", wrote)
    ref = loader.Library("tanh", "serialized")
    f, g = lib.function("reference"), ref.function("reference")
    args = [casadi.DM.ones(f.sparsity_in(i)) * 0.3 for i in range(f.n_in())]
    for a, b in zip(f.call(args), g.call(args)):
        assert float(casadi.norm_inf(a - b)) <= 1e-12 * (1 + float(casadi.norm_inf(b)))
    monkeypatch.setattr(casadi, "__version__", "3.6.0")
    monkeypatch.setattr(loader, "find_compiler", lambda: None)
    with pytest.raises(loader.CompileError, match=f"need CasADi {wrote} \\(installed: 3.6.0\\)"
                                                  ".*no C compiler"):
        loader.Library("tanh", "serialized")


# the extras `all` leaves out, and why (pyproject.toml says the same beside each)
NOT_IN_ALL = {"peers": "make bench's comparison packages: no test needs them, numbalsoda "
                       "builds only with a Fortran compiler and JAX is 600 MB"}


def test_extras_test_is_the_core_and_all_is_everything():
    """`test` pulls no other capability's extra (only derive, which the core tests check);
    `all` names every extra; CI installs `all` before README's test command."""
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    name, extras = meta["name"], meta["optional-dependencies"]
    assert name == "odin-navigator"
    (everything,) = extras["all"]
    assert everything.startswith(f"{name}[")
    named = set(everything[len(name) + 1:-1].split(","))
    assert named == set(extras) - {"all"} - set(NOT_IN_ALL), \
        set(extras) - {"all"} - set(NOT_IN_ALL) - named
    others = {"dask", "sdp", "fmi", "control", "netcdf", "bench"}
    own = {r.split("[")[1].rstrip("]") for r in extras["test"] if r.startswith(name + "[")}
    assert own == {"derive"} and not own & others
    heavy = ("dask", "cvxpy", "fmpy", "libcosimpy", "control", "xarray")
    assert not [r for r in extras["test"] if r.split(">")[0].split("[")[0] in heavy]
    ci = (ROOT / ".ci" / "run").read_text()
    readme_command = "pip install -e '.[test]' && python -m pytest"
    assert readme_command in (ROOT / "README.md").read_text() and readme_command in ci
    assert ci.index("pip install -q -e '.[all]'") < ci.index('eval "$test_command"')
