"""Cold start: the README's ten-line forecast in a fresh Python process, no compilation cache.

Extracts the first ```python block after "## A Fisher forecast in ten lines" from README.md,
runs it `--repeats` times in new processes and prints one JSON line per run: wall seconds of
the whole process, and inside it the seconds to `import jax`, `import jaxsiren` and the
seconds XLA spent compiling (JAX's own monitoring events). `import jaxsiren` is lazy (its
modules load when the lines first use them, inside the ten lines' time), so it is ~0 s.

Usage: python benchmarks/bench_cold_start.py [--repeats 3]
"""

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path

from _common import emit

README = Path(__file__).resolve().parents[1] / "README.md"

PROLOGUE = """
import time
_t0 = time.perf_counter()
import jax
_t_jax = time.perf_counter() - _t0
_compile = []
jax.monitoring.register_event_duration_secs_listener(
    lambda event, secs, **kw: _compile.append(secs)
    if event == "/jax/core/compile/backend_compile_duration" else None
)
import jaxsiren
_t_js = time.perf_counter() - _t0 - _t_jax
"""
EPILOGUE = """
import json, sys
print(json.dumps({"import_jax_s": _t_jax, "import_jaxsiren_s": _t_js,
                  "xla_compile_s": sum(_compile), "programs": len(_compile)}), file=sys.stderr)
"""


def ten_lines() -> str:
    text = README.read_text()
    section = text.split("## A Fisher forecast in ten lines", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    code = PROLOGUE + ten_lines() + EPILOGUE
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t0
        inside = json.loads(out.stderr.strip().splitlines()[-1])
        emit({"bench": "cold_start", "wall_s": round(wall, 2), **{k: round(v, 2) for k, v in inside.items()}})


if __name__ == "__main__":
    main()
