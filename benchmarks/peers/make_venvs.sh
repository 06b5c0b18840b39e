#!/usr/bin/env bash
# Builds one virtual environment per peer code, beside this script in .venvs/ (git-ignored).
# Never vendors their code: both come from PyPI at the versions the issue names.
#
# Pins, as each needs on a current machine (Python 3.11, 2026-12):
#   GWFAST 1.1.2 declares jax[cpu]<=0.4.30, numpy<=1.26.4, astropy<6.1, numdifftools==0.9.41,
#     schwimmbad<0.4; its waveforms import them at module level, so all are installed.
#     scipy<1.14: scipy 1.14 removed scipy.integrate.cumtrapz/simps, which GWFAST 1.1.2 calls.
#   gwbench 0.8.9 declares no dependencies; it imports numpy, scipy, sympy, astropy, dill,
#     lalsuite (lal.GreenwichMeanSiderealTime, at import), numdifftools (its numeric derivatives), pandas (PSD files), joblib and
#     mpmath, and jax for its antenna-pattern and waveform JAX back ends (numpy<2: its
#     lambdified sympy derivatives predate numpy 2's copy semantics).
# Usage: bash benchmarks/peers/make_venvs.sh   (about 2 minutes, ~1.5 GB on disk)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
python="${PYTHON:-python3}"

make_venv() {
    local name="$1"
    shift
    local venv="$here/.venvs/$name"
    if [[ -x "$venv/bin/python" ]] && "$venv/bin/python" -c "import $name" 2>/dev/null; then
        echo "$name: $venv exists"
        return
    fi
    "$python" -m venv "$venv"
    "$venv/bin/pip" install -q --upgrade pip
    "$venv/bin/pip" install -q "$@"
    echo "$name: built $venv"
}

make_venv gwfast "gwfast==1.1.2" "scipy<1.14" psutil
make_venv gwbench "gwbench==0.8.9" "numpy<2" "scipy<1.14" sympy "astropy<7" dill mpmath \
    "jax[cpu]==0.4.30" lalsuite numdifftools pandas joblib psutil
