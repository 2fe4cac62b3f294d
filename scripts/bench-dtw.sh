#!/usr/bin/env bash
# Benchmarks our banded DTW against dtaidistance's C implementation on the same inputs and
# checks both compute the same distance: criterion bench core/benches/dtw.rs exports its
# inputs and distances, scripts/bench_dtw.py runs the peer and prints both times.
# The peer lives in a virtual environment at .venv (git-ignored).
set -euo pipefail

readonly DTAIDISTANCE_VERSION="2.5.1"

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "${repo_root}"
target_dir="${CARGO_TARGET_DIR:-${repo_root}/target}"
work="$(mktemp -d)"
trap 'rm -rf "${work}"' EXIT

if [[ ! -x .venv/bin/python ]]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet "dtaidistance==${DTAIDISTANCE_VERSION}" numpy

DEEPGOAL_DTW_BENCH_DIR="${work}" cargo bench -p deepgoal-core --bench dtw
.venv/bin/python scripts/bench_dtw.py --inputs "${work}" --criterion "${target_dir}/criterion"
