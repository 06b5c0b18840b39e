"""A benchmark command run for a reference commit and for this checkout, alternately, on
the same machine: the way to judge a change when the machine's own speed moves.

This project's VM has run the same commit 2-3x slower from one day to the next, so a
figure in seconds says as much about the hour as about the code. Run side by side, in
alternating rounds (reference, candidate, reference, ...), both see the same machine; the
ratio of their medians is the change's own effect, and the reference's figure today
against the one it measured when it landed is the machine's.

The reference is checked out with ``git worktree`` into a temporary folder (removed at the
end) and run with ``PYTHONPATH`` pointing at it, so it uses this checkout's virtual
environment; the candidate is the working tree itself. ``{tree}`` in the command is that
tree's root (``python {tree}/benchmarks/bench_fisher.py``), ``{out}`` a fresh empty
folder per run. Each tree has its own JAXSIREN_CACHE_DIR for the whole session, so
compiled programs of one never serve the other: with ``--warm`` each tree runs the command
once, untimed, before the rounds (a warm cache, as a user's second run); with ``--cold``
every run starts from an empty cache. The test suite's conftest uses a JAXSIREN_CACHE_DIR
it finds, so time the suite with ``--cold`` when it runs more than one round (CI's cold
cache each time).

Prints one JSON line per run: wall seconds; CPU seconds and peak RSS of the command, its
children included, from `os.wait4`; and under "output" the command's own last line when
that is a JSON object (the benchmark scripts' figures). Then a summary line per tree with
the ratio of its median wall time to the reference's. A run that fails stops it, with
the tail of its log.

Usage:
    python benchmarks/bench_against.py --ref 23aa427 --warm --rounds 2 -- \\
        python -m jaxsiren.cli --quiet reproduce --fast --out {out}
    python benchmarks/bench_against.py --ref 23aa427 --cold --rounds 1 -- \\
        python -m pytest -q -n 2 --dist loadfile -p no:cacheprovider {tree}/tests
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str:
    done = subprocess.run(["git", "-C", str(REPO), *args], check=True, capture_output=True, text=True)
    return done.stdout.strip()


def run_once(command: list[str], tree: Path, env: dict, scratch: Path) -> dict:
    """One timed run of `command` ({tree} and {out} filled in) in `scratch`: its wall
    seconds, and from `os.wait4` its own CPU seconds (with its waited-for children) and
    peak RSS."""
    out = Path(tempfile.mkdtemp(prefix="out-", dir=scratch))
    argv = [a.replace("{tree}", str(tree)).replace("{out}", str(out)) for a in command]
    log = scratch / "last-run.log"
    with open(log, "w") as sink:
        t0 = time.perf_counter()
        child = subprocess.Popen(argv, cwd=scratch, env=env, stdout=sink, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(child.pid, 0)
        wall = time.perf_counter() - t0
    child.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
    shutil.rmtree(out, ignore_errors=True)
    if child.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} exited {child.returncode}:\n{log.read_text()[-3000:]}")
    record = {
        "wall_s": round(wall, 2),
        "cpu_s": round(usage.ru_utime + usage.ru_stime, 2),
        "peak_rss_mb": round(usage.ru_maxrss / 1024.0),
    }
    last = (log.read_text().strip().splitlines() or [""])[-1]
    try:  # a benchmark script's own figures: its last line, when that is a JSON object
        figures = json.loads(last)
    except ValueError:
        return record
    return {**record, "output": figures} if isinstance(figures, dict) else record


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ref", required=True, help="the reference commit (any git revision)")
    parser.add_argument("--rounds", type=int, default=2, help="timed runs of each tree (default 2)")
    cache = parser.add_mutually_exclusive_group()
    cache.add_argument("--warm", action="store_true", help="one untimed run per tree first (a warm cache)")
    cache.add_argument("--cold", action="store_true", help="an empty compilation cache for every run")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="after --: the command to time")
    args = parser.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the command to time after --")
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    ref = _git("rev-parse", "--short", args.ref) + " (ref)"  # distinct even when it is HEAD
    head = _git("rev-parse", "--short", "HEAD") + ("+changes" if _git("status", "--porcelain") else "")
    scratch = Path(tempfile.mkdtemp(prefix="bench-against-"))
    ref_tree = scratch / "ref"
    _git("worktree", "add", "--detach", "--force", str(ref_tree), args.ref)
    try:
        trees = {ref: ref_tree, head: REPO}
        envs = {}
        for name, tree in trees.items():
            path = [str(tree), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
            env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
            env["JAXSIREN_CACHE_DIR"] = str(scratch / f"cache-{'ref' if tree == ref_tree else 'candidate'}")
            envs[name] = env
            if args.warm:
                run_once(command, tree, env, scratch)
        walls: dict[str, list[float]] = {name: [] for name in trees}
        for i in range(args.rounds):
            for name, tree in trees.items():
                if args.cold:
                    shutil.rmtree(envs[name]["JAXSIREN_CACHE_DIR"], ignore_errors=True)
                record = run_once(command, tree, envs[name], scratch)
                walls[name].append(record["wall_s"])
                print(json.dumps({"tree": name, "round": i, **record}), flush=True)
        ref_median = statistics.median(walls[ref])
        for name, w in walls.items():
            median = statistics.median(w)
            summary = {"tree": name, "median_wall_s": round(median, 2), "runs": w}
            summary["ratio_to_ref"] = round(median / ref_median, 3)
            print(json.dumps(summary))
    finally:
        _git("worktree", "remove", "--force", str(ref_tree))
        shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
