"""Where the test suite's time goes: the README's test command, profiled test by test.

Runs ``python -m pytest -q -n 2 --dist loadfile`` (or the pytest arguments given after
``--``) with this file loaded as a pytest plugin in every process that runs tests. Each
such process records, for every test: its wall and CPU time (its own, and that of the
subprocesses it waited for), and JAX's tracing, lowering and backend-compile seconds and
programs (JAX's ``/jax/core/compile/*_duration`` monitoring events, as the listener sees
them: nothing of JAX is patched); and when it configured, started its first test, ended
its last and finished. The run then prints:

- wall time and CPU seconds of the whole process tree, and the cores kept busy;
- the start (launch to the first test) and the end (last test to exit), and when each
  worker was configured (JAX started, tests collected next) and was done;
- each worker's files in order, with start and end times: how the workers were balanced;
- the tests that took longest, with their compile share; the programs that took longest
  to compile, summed over the suite.

Usage: python benchmarks/bench_suite.py [--top N] [--json PATH] [-- PYTEST ARGS]

``--json`` also keeps each test's compiled programs by name (count and seconds): a program
family compiled in many tests, at different shapes, shows where tests could share one.

The plugin's records go to a temporary folder, removed afterwards. The suite runs as CI
runs it (its own fresh compilation-cache folder, conftest.py).
"""

import argparse
import collections
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

_DIR_VAR = "JAXSIREN_BENCH_SUITE_DIR"
_EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace_s",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
    "/jax/core/compile/backend_compile_duration": "compile_s",
}
_now = {"trace_s": 0.0, "lower_s": 0.0, "compile_s": 0.0, "programs": 0}
_programs: dict[str, list] = collections.defaultdict(lambda: [0, 0.0])  # name -> [count, s]
_test_programs: dict[str, list] = collections.defaultdict(lambda: [0, 0.0])  # the same, this test
_tests: list[dict] = []
_marks: dict[str, float] = {}


def _listen(event, secs, fun_name="?", **kw):
    key = _EVENTS.get(event)
    if key is None:
        return
    _now[key] += secs
    if key == "compile_s":
        _now["programs"] += 1
        for programs in (_programs, _test_programs):
            programs[fun_name][0] += 1
            programs[fun_name][1] += secs


def pytest_configure(config):
    _marks["configure"] = time.time()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    # JAX's events are listened to from a process's first test on: the xdist controller,
    # which runs none, never imports JAX (compiles at collection belong to no test anyway).
    if not _tests and os.environ.get(_DIR_VAR):
        import jax

        jax.monitoring.register_event_duration_secs_listener(_listen)
    before, t0, cpu0, kids0 = dict(_now), time.time(), time.process_time(), _children_cpu()
    _test_programs.clear()
    yield
    rec = {"test": item.nodeid, "start": t0, "wall_s": time.time() - t0, "cpu_s": time.process_time() - cpu0,
           "subprocess_cpu_s": _children_cpu() - kids0}  # fmt: skip
    rec.update({k: _now[k] - before[k] for k in _now}, compiled=dict(_test_programs))
    _tests.append(rec)


def pytest_unconfigure(config):
    folder = os.environ.get(_DIR_VAR)
    if not folder or not _tests:  # not profiling, or a process that ran no test
        return
    _marks["unconfigure"] = time.time()
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    record = {"worker": worker, "marks": _marks, "tests": _tests, "programs": dict(_programs)}
    with open(Path(folder) / f"{worker}.json", "w") as f:
        json.dump(record, f)


def _children_cpu() -> float:
    t = os.times()
    return t.children_user + t.children_system


def _report(records: list[dict], launch: float, end: float, cpu_s: float, top: int) -> dict:
    tests = [t | {"worker": r["worker"]} for r in records for t in r["tests"]]
    first = min(t["start"] for t in tests)
    last = max(t["start"] + t["wall_s"] for t in tests)
    wall = end - launch
    print(f"wall {wall:.1f} s, CPU {cpu_s:.1f} s (user + sys, every process): {cpu_s / wall:.2f} cores busy")
    print(f"start: {first - launch:.1f} s to the first test; end: {end - last:.1f} s after the last")
    totals = {k: sum(t[k] for t in tests) for k in ("trace_s", "lower_s", "compile_s", "programs")}
    print("in tests: trace {trace_s:.1f} s, lower {lower_s:.1f} s, backend compile {compile_s:.1f} s, "
          "{programs} programs".format(**totals))  # fmt: skip
    for r in records:
        m = {k: v - launch for k, v in r["marks"].items()}
        print(f"\n{r['worker']}: {sum(t['wall_s'] for t in r['tests']):.1f} s of tests; configured at "
              f"{m['configure']:.1f} s, done at {m['unconfigure']:.1f} s")  # fmt: skip
        files = {}
        for t in r["tests"]:
            f = files.setdefault(t["test"].split("::")[0], [t["start"], 0.0])
            f[1] = t["start"] + t["wall_s"]
        for name, (a, b) in files.items():
            print(f"  {a - launch:7.1f} -> {b - launch:7.1f} s  {name}")
    print("\nlongest tests (wall, CPU with its subprocesses, backend compile, programs):")
    for t in sorted(tests, key=lambda t: -t["wall_s"])[:top]:
        cpu = t["cpu_s"] + t["subprocess_cpu_s"]
        print(f"  {t['wall_s']:6.1f} {cpu:6.1f} {t['compile_s']:6.1f} {t['programs']:5d}  {t['test']}")
    programs = collections.defaultdict(lambda: [0, 0.0])
    for r in records:
        for name, (n, s) in r["programs"].items():
            programs[name][0] += n
            programs[name][1] += s
    print("\nprograms by backend compile time (seconds, compiles):")
    for name, (n, s) in sorted(programs.items(), key=lambda kv: -kv[1][1])[:top]:
        print(f"  {s:6.1f} {n:5d}  {name}")
    return {"wall_s": wall, "cpu_s": cpu_s, "start_s": first - launch, "end_s": end - last, **totals,
            "tests": tests, "programs": programs}  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--top", type=int, default=15, help="tests and programs listed (default 15)")
    parser.add_argument("--json", type=Path, help="write every record and the totals here")
    parser.add_argument("pytest_args", nargs="*", help="after --: pytest's arguments")
    args = parser.parse_args(argv)
    pytest_args = args.pytest_args or ["-q", "-n", "2", "--dist", "loadfile"]
    here = str(Path(__file__).resolve().parent)
    with tempfile.TemporaryDirectory(prefix="jaxsiren-bench-suite-") as folder:
        env = {**os.environ, _DIR_VAR: folder}
        env["PYTHONPATH"] = os.pathsep.join(p for p in (here, env.get("PYTHONPATH")) if p)
        launch = time.time()
        command = [sys.executable, "-m", "pytest", "-p", "bench_suite", *pytest_args]
        rc = subprocess.call(command, env=env, cwd=Path(here).parent)
        end = time.time()
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        records = [json.loads(p.read_text()) for p in sorted(Path(folder).glob("*.json"))]
    print(f"\npytest exited with status {rc}")
    if not records:
        return rc or 1
    summary = _report(records, launch, end, usage.ru_utime + usage.ru_stime, args.top)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1))
    return rc


if __name__ == "__main__":
    sys.exit(main())
