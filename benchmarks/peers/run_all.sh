#!/usr/bin/env bash
# The whole peer comparison, one step after another on this machine (about 20 minutes on a
# 2-core CPU, most of it GWFAST's Fisher matrices): venvs, events and jaxsiren's results,
# GWFAST, gwbench, the tables in benchmarks/README.md. Not part of .ci/run.
# Usage, from the repository root with jaxsiren's venv active:
#   bash benchmarks/peers/run_all.sh [n_events]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
n="${1:-50}"
bash "$here/make_venvs.sh"
python "$here/events.py" --events "$n"
"$here/.venvs/gwfast/bin/python" "$here/run_gwfast.py"
"$here/.venvs/gwbench/bin/python" "$here/run_gwbench.py"
python "$here/compare.py"
