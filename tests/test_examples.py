"""Every example runs (with --small) and writes what it says."""

import contextlib
import io
import pathlib
import runpy
import sys

import matplotlib.pyplot as plt
import pytest

EXAMPLES = sorted((pathlib.Path(__file__).parent.parent / "examples").glob("[0-9][0-9]_*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script, tmp_path, monkeypatch):
    # In this process, as `python script --small --out DIR` would run it: the programs
    # this worker has compiled are reused instead of compiled again in a new process.
    monkeypatch.setattr(sys, "argv", [str(script), "--small", "--out", str(tmp_path)])
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        runpy.run_path(str(script), run_name="__main__")
    plt.close("all")
    assert "wrote" in printed.getvalue()
    assert any(tmp_path.iterdir())
