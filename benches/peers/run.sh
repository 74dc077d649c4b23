#!/usr/bin/env bash
# spinrig against its Python peers (ROSS, scipy) side by side: makes benches/peers/.venv with
# the peers on first use, builds spinrig, runs benches/peers/run.py with one BLAS thread.
#   benches/peers/run.sh [--rounds N] [--json]
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=benches/peers/.venv
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet ross-rotordynamics 'plotly<6' mcap protobuf scipy
fi
cargo build --release --quiet
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
exec "$venv/bin/python" benches/peers/run.py "$@"
