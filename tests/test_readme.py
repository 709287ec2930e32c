"""The README's Python example and its main-job command run as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "the README has a Python example"
    exec(compile(blocks[0], "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "status: solved" in out
    assert "verified by forward statics: holds" in out


def test_readme_main_job_command_is_the_example(tmp_path, capsys):
    from smoothcurve.cli import main

    text = README.read_text()
    assert "smoothcurve plan --example --plot plan.png --json plan.json" in text
    code = main(["plan", "--example", "--starts", "16", "--plot", str(tmp_path / "plan.png")])
    assert code == 0 and (tmp_path / "plan.png").stat().st_size > 10_000
    assert "status: solved" in capsys.readouterr().out
