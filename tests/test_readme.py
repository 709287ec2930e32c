"""The README and the docs say what the package does: the README's Python example, its main-job
command and its problem file run as written, every command line they show parses with the CLI's
own parser, every ``smoothcurve`` subcommand the README names exists, every relative link points
to a file (and heading) that exists, and the README stays a short guide. In the slow tier every
Python block of the docs runs too."""

import os
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").rglob("*.md"))
MAX_README_LINES = 200
MAIN_JOB = "smoothcurve plan --example --plot plan.png --json plan.json"
# every subcommand the README names; each must exist in the parser, none is skipped
SUBCOMMANDS = {"plan", "statics", "trajectory", "batch", "merge", "calibrate", "warmup"}

FENCE = re.compile(r"^```(\w*)\n(.*?)^```", flags=re.S | re.M)


def _blocks(text: str, language: str) -> list[str]:
    return [body for lang, body in FENCE.findall(text) if lang == language]


def _block_commands(text: str) -> list[str]:
    """The lines of ``text``'s bash blocks that run ``smoothcurve``."""
    lines = [line.strip() for block in _blocks(text, "bash") for line in block.splitlines()]
    return [line for line in lines if line.startswith("smoothcurve ")]


def _inline_commands(text: str) -> list[str]:
    """The inline code spans of ``text`` (outside its blocks) that start with ``smoothcurve``."""
    spans = re.findall(r"`([^`\n]+)`", FENCE.sub("", text))
    return [span for span in spans if span.startswith("smoothcurve ")]


def _commands(text: str) -> list[str]:
    return _block_commands(text) + _inline_commands(text)


def test_readme_python_example_runs(capsys):
    blocks = _blocks(README.read_text(), "python")
    assert blocks, "the README has a Python example"
    exec(compile(blocks[0], "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "status: solved" in out
    assert "verified by forward statics: holds" in out


def test_readme_main_job_command_is_the_example(tmp_path, capsys):
    from smoothcurve.cli import main

    text = README.read_text()
    assert MAIN_JOB in text
    code = main(["plan", "--example", "--starts", "16", "--plot", str(tmp_path / "plan.png")])
    assert code == 0 and (tmp_path / "plan.png").stat().st_size > 10_000
    assert "status: solved" in capsys.readouterr().out


def test_readme_problem_file_plans(tmp_path, capsys):
    """The README's minimal TOML problem, saved as a file, is planned and solved (it is the
    built-in example's scene, so it shares the example's compiled programs)."""
    from smoothcurve.cli import main

    blocks = _blocks(README.read_text(), "toml")
    assert len(blocks) == 1, "the README shows one problem file"
    problem = tmp_path / "problem.toml"
    problem.write_text(blocks[0])
    out = tmp_path / "plan.json"
    code = main(["plan", str(problem), "--starts", "16", "--json", str(out)])
    assert code == 0 and out.stat().st_size > 1000
    assert "status: solved" in capsys.readouterr().out


def test_readme_subcommands_exist(capsys):
    """Every ``smoothcurve <subcommand>`` of the README is one of the parser's, and its
    ``--help`` works."""
    from smoothcurve.cli import build_parser, main

    mentioned = {
        m.group(1)
        for c in _commands(README.read_text())
        if (m := re.match(r"smoothcurve ([a-z][a-z-]*)", c))
    }
    parser = build_parser()
    commands = set(next(a for a in parser._actions if a.dest == "command").choices)
    assert mentioned == SUBCOMMANDS, "the README names every subcommand, and only those"
    assert SUBCOMMANDS <= commands, f"missing from the CLI: {sorted(SUBCOMMANDS - commands)}"
    for command in sorted(SUBCOMMANDS):
        with pytest.raises(SystemExit) as exit_:
            main([command, "--help"])
        assert exit_.value.code == 0, command
        assert f"smoothcurve {command}" in capsys.readouterr().out


@pytest.mark.parametrize("path", [README, *DOCS], ids=lambda p: str(p.relative_to(ROOT)))
def test_command_lines_parse(path):
    """Every ``smoothcurve ...`` command of the README and the docs is accepted by the CLI's
    parser, options and their arguments as written (nothing is run): each line of their bash
    blocks, and each inline command with arguments, but not a bare subcommand's name nor a
    usage line with placeholders (``<command>``, ``[--x | y ...]``)."""
    from smoothcurve.cli import build_parser

    text = path.read_text()
    inline = [c for c in _inline_commands(text) if len(shlex.split(c)) > 2]  # not a bare name
    bad = []
    for line in _block_commands(text) + inline:
        words = shlex.split(line, comments=True)
        if re.search(r"[<>\[\]|]|\.\.\.", line):
            continue
        try:
            build_parser().parse_args(words[1:])
        except SystemExit as exit_:
            if exit_.code != 0:  # --help exits 0
                bad.append(line)
    assert not bad, f"{path.name}: the CLI refuses {bad}"


@pytest.mark.parametrize("path", [README, *DOCS], ids=lambda p: str(p.relative_to(ROOT)))
def test_scripts_named_exist(path):
    """Every ``python benchmarks/... .py`` or ``notebooks/... .py`` script a page names exists."""
    scripts = re.findall(r"python ((?:benchmarks|notebooks)/[\w/]+\.py)", path.read_text())
    missing = [s for s in scripts if not (ROOT / s).is_file()]
    assert not missing, f"{path.name} names missing scripts: {missing}"


def _slugs(path: Path) -> set[str]:
    """GitHub's anchors of the Markdown file's headings."""
    seen: dict[str, int] = {}
    out = set()
    for heading in re.findall(r"^#{1,6} +(.+?) *#*$", FENCE.sub("", path.read_text()), re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


@pytest.mark.parametrize("path", [README, *DOCS], ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_exist(path):
    """Every relative link (and image) points to an existing file, and an anchor into a
    Markdown page to one of its headings."""
    text = FENCE.sub("", path.read_text())
    links = re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", text)
    assert path != README or links, "the README links to its docs"
    broken = []
    for link in links:
        if re.match(r"[a-z][a-z0-9+.-]*:", link):  # http:, https:, mailto:
            continue
        target, _, anchor = link.partition("#")
        file = (path.parent / target).resolve() if target else path
        if not file.exists() or ROOT not in file.parents:
            broken.append(link)
        elif anchor and file.suffix == ".md" and anchor not in _slugs(file):
            broken.append(link)
    assert not broken, f"{path.name}: broken links {broken}"


def test_readme_is_a_short_guide():
    text = README.read_text()
    assert len(text.splitlines()) <= MAX_README_LINES
    assert 'pip install -e ".[dev]"' in text  # the command CI runs (.ci/run)
    assert 'pip install -e ".[dev]"' in (ROOT / ".ci" / "run").read_text()
    assert os.access(ROOT / ".ci" / "run", os.X_OK)
    for page in ("verdicts.md", "model.md", "index.md", "CHANGELOG.md", "benchmarks.md"):
        assert f"docs/{page}" in text


def test_readme_test_commands_exist(pytestconfig):
    """The README's two test tiers: ``pytest`` and ``pytest --slow`` (an option of conftest)."""
    text = README.read_text()
    assert re.search(r"^pytest +#", text, re.M) and re.search(r"^pytest --slow +#", text, re.M)
    assert pytestconfig.getoption("--slow") in (True, False)


@pytest.mark.slow
@pytest.mark.parametrize(
    "path",
    [p for p in DOCS if _blocks(p.read_text(), "python")],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_docs_python_examples_run(path, tmp_path, monkeypatch):
    """Every Python block of the docs runs as written, from a folder where the package's
    example files sit at the paths the docs name (``smoothcurve/examples/...``)."""
    (tmp_path / "smoothcurve").symlink_to(ROOT / "smoothcurve")
    monkeypatch.chdir(tmp_path)
    for i, block in enumerate(_blocks(path.read_text(), "python")):
        exec(compile(block, f"{path.name}, block {i + 1}", "exec"), {})
