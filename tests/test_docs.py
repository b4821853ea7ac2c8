"""The documentation holds: every relative link and image in README.md and docs/ resolves (the
file exists, and a #fragment names a heading of it), and every command line the pages show
parses with the command's real parser.

A command line is a line of a code block, or an inline code span, that starts with `odin ` or
`python -m odin` and is concrete: a synopsis with placeholders (`[--preset P | ...]`, FILE, N)
is not one and is left out. `python -m odin.X ...` is parsed as `odin X ...` where X is a
command of odin.cli.COMMANDS; a module that parses its own arguments (no ``configure``) is held
to its `--help`: every option the line uses must be one the help lists.
"""
import functools
import importlib
import pathlib
import re
import shlex
import subprocess
import sys

import pytest

from odin import cli, errors

ROOT = pathlib.Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
_FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
_INLINE = re.compile(r"`([^`\n]+)`")
_PLACEHOLDER = re.compile(r"\[|\]|\||\.\.\.|…|<|>|^[A-Z][A-Z_0-9]*$")


def _slug(heading):
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def _anchors(path):
    text = _FENCE.sub("", path.read_text())
    return {_slug(m.group(1)) for m in re.finditer(r"(?m)^#{1,6} (.*)$", text)}


def _links():
    for page in PAGES:
        text = _FENCE.sub("", page.read_text())
        for m in _LINK.finditer(text):
            target = m.group(1)
            if re.match(r"[a-z][a-z0-9+.-]*:", target):   # http:, mailto: ...
                continue
            yield page, target


def test_every_relative_link_and_image_resolves():
    bad, n = [], 0
    for page, target in _links():
        n += 1
        file, _, frag = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists():
            bad.append(f"{page.relative_to(ROOT)}: {target} (no such file)")
        elif frag and dest.suffix == ".md" and frag not in _anchors(dest):
            bad.append(f"{page.relative_to(ROOT)}: {target} (no heading #{frag} in "
                       f"{dest.relative_to(ROOT)})")
    assert n > 40, f"only {n} links found: the scan is broken"
    assert not bad, "broken links:\n" + "\n".join(bad)


def test_the_link_check_sees_a_broken_link(tmp_path):
    page = tmp_path / "p.md"
    page.write_text("# Top\n[ok](p.md#top) [gone](missing.md) [bad](p.md#nowhere)\n")
    found = [t for t in _LINK.findall(page.read_text())]
    assert found == ["p.md#top", "missing.md", "p.md#nowhere"]
    assert _anchors(page) == {"top"}


def _command_lines():
    for page in PAGES:
        text = page.read_text()
        candidates = []
        for block in _FENCE.findall(text):
            joined = re.sub(r"\\\n\s*", " ", block)
            candidates += [re.sub(r"\s+#\s.*$", "", line).strip()
                           for line in joined.splitlines()]
        rest = _FENCE.sub("", text)
        # indented code blocks (four spaces) in docs
        rest_lines = re.sub(r"\\\n\s*", " ", rest).splitlines()
        candidates += [line.strip() for line in rest_lines if line.startswith("    ")]
        candidates += [m.group(1).strip() for m in _INLINE.finditer(rest)]
        for line in candidates:
            line = re.sub(r"\s+#\s.*$", "", line.removeprefix("$ ")).strip()
            if not re.match(r"(odin|python -m odin(\.\w+)*)( |$)", line):
                continue
            words = shlex.split(line)
            if any(_PLACEHOLDER.search(w) for w in words):
                continue
            yield page, line, words


def _as_odin_argv(words):
    """['odin', 'sim', ...] or ['python', '-m', 'odin.sim', ...] -> (module, argv of odin)."""
    if words[0] == "odin":
        return words[1:]
    mod = words[2]
    if mod == "odin":
        return words[3:]
    name = mod.split(".", 1)[1]
    return [name, *words[3:]]


@functools.lru_cache(maxsize=None)
def _help_options(module):
    out = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True,
                         text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, f"python -m {module} --help failed: {out.stderr}"
    return set(re.findall(r"(?<![\w-])(--?[A-Za-z][\w-]*)", out.stdout))


@functools.lru_cache(maxsize=None)
def _odin_parser():
    return cli.build_parser()


def _parses(argv):
    """None when ``odin argv`` parses, else the error."""
    if not argv or argv[0] in ("--help", "--version"):
        return None
    name = argv[0]
    if name in cli.COMMANDS:
        modname = cli.COMMANDS[name][0]
    else:
        modname = f"odin.{name}"
    try:
        mod = importlib.import_module(modname)
    except ImportError as e:
        return f"no module {modname}: {e}"
    if name in cli.COMMANDS and hasattr(mod, "configure"):
        try:
            cli.parse(_odin_parser(), argv)
        except errors.InputError as e:
            return str(e)
        except SystemExit as e:   # --help inside a sub-command
            return None if e.code == 0 else f"exit {e.code}"
        return None
    known = _help_options(modname)
    unknown = [w.split("=")[0] for w in argv[1:]
               if w.startswith("-") and w.split("=")[0] not in known]
    return f"options not in python -m {modname} --help: {unknown}" if unknown else None


def test_every_command_line_shown_parses():
    bad, n = [], 0
    for page, line, words in _command_lines():
        n += 1
        err = _parses(_as_odin_argv(words))
        if err:
            bad.append(f"{page.relative_to(ROOT)}: {line}\n    {err}")
    assert n >= 30, f"only {n} command lines found: the scan is broken"
    assert not bad, "command lines that do not parse:\n" + "\n".join(bad)


def test_the_command_check_refuses_a_wrong_line():
    assert _parses(["sim", "--preset", "fast"]) is None
    assert "--no-such" in _parses(["sim", "--no-such-option"])
    assert _parses(["sim", "--preset", "nonsense"])
    assert _parses(["sim", "--preset", "fast", "--scenario", "fast"])   # mutually exclusive


# --- python -m odin.X names a program ---------------------------------------------------------

_PYTHON_M = re.compile(r"-m (odin(?:\.\w+)*)(?!\w|\.[\w<])")  # whole; not odin.commands.<name>
# where a command line can be written down: the Makefile, CI, the pages, the scenarios' headers,
# the code's messages and docstrings, the examples, the bench and the tools
_WRITTEN = ["Makefile", ".ci/run", "README.md", "docs/*.md", "scenarios/*.toml", "odin/**/*.py",
            "examples/*", "bench/*.py", "tools/*.py"]


def _runs_as_program(module):
    """True when ``python -m module`` runs something: a package with __main__.py, or a module
    whose ``if __name__ == "__main__":`` block does more than say it is a library."""
    path = ROOT.joinpath(*module.split("."))
    if (path / "__main__.py").is_file():
        return True
    src = path.with_suffix(".py")
    if not src.is_file():
        return False
    block = src.read_text().partition('if __name__ == "__main__":')[2]
    return bool(block.strip()) and "not_a_command" not in block


def test_every_python_m_written_down_names_a_program():
    """`make robustness` ran `python -m odin.robustness`, a library module since the programs
    moved to odin/commands/: it did nothing and exited 0; scenarios/tuned.toml named
    `python -m odin.gains tune` the same way."""
    bad, seen = [], set()
    for pattern in _WRITTEN:
        for f in sorted(ROOT.glob(pattern)):
            if not f.is_file():
                continue
            for n, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
                for m in _PYTHON_M.finditer(line):
                    seen.add(m.group(1))
                    if not _runs_as_program(m.group(1)):
                        bad.append(f"{f.relative_to(ROOT)}:{n}: python -m {m.group(1)}")
    assert {"odin", "odin.sim", "odin.cli", "odin.commands.robustness"} <= seen, seen
    assert not bad, "python -m of a module that is not a program:\n" + "\n".join(bad)


def test_the_program_check_tells_a_library_from_a_program():
    assert _runs_as_program("odin.commands.robustness") and _runs_as_program("odin")
    assert not _runs_as_program("odin.robustness") and not _runs_as_program("odin.metrics")
    assert not _runs_as_program("odin.no_such_module")


@pytest.mark.parametrize("module, command", [("odin.gains", "odin gains"),
                                             ("odin.robustness",
                                              "python -m odin.commands.robustness")])
def test_a_library_module_run_as_a_program_says_which_command_to_run(module, command):
    out = subprocess.run([sys.executable, "-m", module, "tune"], capture_output=True,
                         text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr == (f"error: {module} is a library module, not a program: run "
                          f"`{command}` (`odin --help` lists the commands)\n")


def test_the_readme_is_a_front_page():
    size = len((ROOT / "README.md").read_bytes())
    assert size <= 16_000, f"README.md is {size} bytes: move detail to a page under docs/"
