"""The `jaxsiren` command end to end: reproduce --fast, the stage commands, bad input."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from jaxsiren import cli


def _numbers(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _numbers(v)
    elif isinstance(x, list):
        for v in x:
            yield from _numbers(v)
    elif isinstance(x, int | float) and not isinstance(x, bool):
        yield x


def _comparable(path):
    res = json.loads(path.read_text())
    res.pop("wall_time_s")
    res.pop("resumed_units")
    return res


def test_reproduce_fast_and_resume_after_a_kill(tmp_path):
    """reproduce --fast end to end; then a second run, SIGKILLed (no cleanup runs) once its
    first catalog is stored, resumed with --resume: it must reuse the stored stages, never a
    partial file, and end with the uninterrupted run's results.json.

    The runs share the CLI's compilation cache (this test run's folder, conftest.py): the
    first compiles cold, the killed one reads the programs back, as a user's second run
    does, so the kill lands on a warm run."""
    out, part = tmp_path / "results", tmp_path / "part"
    assert cli.main(["--quiet", "reproduce", "--fast", "--out", str(out)]) == 0
    cmd = [sys.executable, "-m", "jaxsiren.cli", "--quiet", "reproduce", "--fast"]
    victim = subprocess.Popen(
        [*cmd, "--out", str(part)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 600
    while not (part / "stages" / "catalog_A.pkl").exists():  # its first stored unit
        assert victim.poll() is None and time.monotonic() < deadline, "the run ended before its catalogs"
        time.sleep(0.05)
    time.sleep(0.2)  # killed while it makes the next catalogs
    os.kill(victim.pid, signal.SIGKILL)
    assert victim.wait() == -signal.SIGKILL
    assert not (part / "results.json").exists()
    args = ["--quiet", "reproduce", "--fast", "--resume", "--out", str(part)]
    assert cli.main(args) == 0
    assert _comparable(part / "results.json") == _comparable(out / "results.json")
    resumed = json.loads((part / "results.json").read_text())["resumed_units"]
    assert "catalog_A" in resumed and "lcdm_A" not in resumed  # kept what was stored, made the rest
    assert json.loads((out / "results.json").read_text())["resumed_units"] == []
    report = (out / "REPORT.md").read_text()
    # Every file the report names exists.
    named = re.findall(r"\]\(([^)]+)\)", report)
    assert len(named) >= 15
    for rel in named:
        assert (out / rel).is_file(), rel
    res = json.loads((out / "results.json").read_text())
    # Every number in results.json is finite (non-finite values are written as null).
    assert all(math.isfinite(x) for x in _numbers(res))
    for k in "ABCD":
        c = res["catalogs"][k]
        for key in (
            "acceptance_rate",
            "snr_mean",
            "snr_std",
            "sigma_H0_over_H0",
            "sigma_Om",
            "n_events_for_1pct_H0",
        ):
            assert isinstance(c[key], float), key
            assert key in c["paper"]
        assert set(c["mcmc"] or {}) <= {"H0", "Om"} and "gp_z_10pct" in c
    assert set(res["further"]) == {"varied_mean", "sfr", "iota_prior"}
    # Beyond the paper: the same events with the full budget can only lose precision.
    ref = res["referee"]
    # The smoke run leaves the realistic twins and sky areas to the full run (test_referee.py).
    assert set(ref["budget"]) == set("ABCD") and not ref["sky"]
    for e in ref["budget"].values():
        assert e["full budget"]["sigma_H0_over_H0"] >= e["paper budget"]["sigma_H0_over_H0"]
    assert "## Error budget beyond the paper" in report and "full run (not `--fast`)" in report
    # No NaN in the report's text either (a missing number is written as such).
    assert not re.search(r"\bnan\b", report, flags=re.IGNORECASE)


@pytest.fixture(scope="module")
def small_catalog(tmp_path_factory):
    d = tmp_path_factory.mktemp("cat")
    path = d / "D.csv"
    assert cli.main(["--quiet", "simulate", "D", "--events", "40", "--out", str(path)]) == 0
    return path


def test_stage_commands(small_catalog, tmp_path, capsys):
    assert cli.main(["gp", str(small_catalog), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "D_gp.png").is_file() and (tmp_path / "D_gp.json").is_file()
    assert cli.main(["--quiet", "plot", str(small_catalog), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "D_error_z.png").is_file()
    assert "H(z) to 10%" in capsys.readouterr().out


def test_main_gives_the_process_back(tmp_path, monkeypatch):
    # The CLI's compilation cache is on while a command runs and off again after it, so a
    # Python caller's later programs are not written to it (nor slowed by its keys).
    import jax

    before = jax.config.jax_compilation_cache_dir
    seen = []
    record = lambda args, say: seen.append(jax.config.jax_compilation_cache_dir)  # noqa: E731
    monkeypatch.setitem(cli.COMMANDS, "simulate", record)
    assert cli.main(["--quiet", "simulate", "D", "--out", str(tmp_path / "D.csv")]) == 0
    assert seen == [str(cli.compile_cache_dir())] != [before]
    assert jax.config.jax_compilation_cache_dir == before


def test_bad_input_is_one_line_and_exit_2(small_catalog, tmp_path, capsys):
    assert cli.main(["simulate", "E"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxsiren: error: unknown configuration 'E'") and err.count("\n") == 1
    bad = tmp_path / "bad.csv"
    bad.write_text("not a catalog\n")
    assert cli.main(["fit", str(bad)]) == 2
    assert "malformed catalog" in capsys.readouterr().err
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert cli.main(["reproduce", "--out", str(a_file)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert cli.main(["plot", str(small_catalog), "--out", str(a_file)]) == 2
    with pytest.raises(ValueError):
        cli.main(["--debug", "simulate", "E"])


def test_every_help_prints(capsys):
    # argparse %-formats help strings: a bare "%" (e.g. "1% on H0") made `jaxsiren --help` raise.
    parser = cli.build_parser()
    commands = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices
    for argv in ([], *([c] for c in commands)):
        with pytest.raises(SystemExit) as stop:
            parser.parse_args([*argv, "--help"])
        assert stop.value.code == 0, argv
        assert "usage:" in capsys.readouterr().out


def test_reproduce_stages_come_after_what_they_need():
    from jaxsiren.study import report

    names = [s.name for s in report.STAGES]
    assert len(set(names)) == len(names)
    for i, stage in enumerate(report.STAGES):
        assert set(stage.needs) <= set(names[:i]), stage.name
