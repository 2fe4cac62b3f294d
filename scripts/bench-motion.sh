#!/usr/bin/env bash
# Benchmarks our per-frame motion generation (intention mask + the laser's range image → cells → Gaussian
# score map → 23 scored curves → command) against numpy/scipy on the same inputs and checks
# both give the same cells, scores and best curve: criterion bench core/benches/motion.rs
# exports its inputs and results, scripts/bench_motion.py runs the peer and prints both times.
# The peer lives in a virtual environment at .venv (git-ignored).
set -euo pipefail

readonly NUMPY_VERSION="2.4.6"
readonly SCIPY_VERSION="1.17.1"

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "${repo_root}"
target_dir="${CARGO_TARGET_DIR:-${repo_root}/target}"
work="$(mktemp -d)"
trap 'rm -rf "${work}"' EXIT

if [[ ! -x .venv/bin/python ]]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet "numpy==${NUMPY_VERSION}" "scipy==${SCIPY_VERSION}"

DEEPGOAL_MOTION_BENCH_DIR="${work}" cargo bench -p deepgoal-core --bench motion
.venv/bin/python scripts/bench_motion.py --inputs "${work}" --criterion "${target_dir}/criterion"
