#!/usr/bin/env bash
# Generator inference, one frame, 2 threads, same weights and input: the portable engine and
# tch (criterion bench core/benches/net.rs, --features train) against PyTorch 2.13 eager
# (scripts/bench_net.py). Prints the three medians and the ratios. Run it alone on the machine:
# OpenMP libtorch slows down sharply when other work shares the cores.
#
# PyTorch eager needs the full torch wheel with its CUDA dependencies (~4.7 GB; `import torch`
# fails on the --no-deps install the trainer uses), in its own venv beside the libtorch cache.
set -euo pipefail

readonly TORCH_VERSION="2.13.0"
repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "${repo_root}"
target_dir="${CARGO_TARGET_DIR:-${repo_root}/target}"
export LIBTORCH="${LIBTORCH:-$HOME/.cache/deepgoal-rs/libtorch}"
venv="${DEEPGOAL_TORCH_VENV:-$HOME/.cache/deepgoal-rs/torch-venv}"

scripts/install-libtorch.sh "${LIBTORCH}"
if [[ ! -x "${venv}/bin/python" ]]; then
    python3 -m venv "${venv}"
fi
"${venv}/bin/python" -m pip install --quiet --disable-pip-version-check "torch==${TORCH_VERSION}" safetensors numpy

work="$(mktemp -d)"
trap 'rm -rf "${work}"' EXIT
DEEPGOAL_NET_BENCH_DIR="${work}" cargo bench -p deepgoal-core --features train --bench net
"${venv}/bin/python" scripts/bench_net.py --inputs "${work}"

python3 - "${target_dir}/criterion" "${work}/pytorch.json" <<'PY'
import json, sys
criterion, peer = sys.argv[1], json.load(open(sys.argv[2]))
def median_ms(bench):
    est = json.load(open(f"{criterion}/generator/{bench}/new/estimates.json"))
    return est["median"]["point_estimate"] / 1e6
for name, torch_ms in peer.items():
    portable, tch = median_ms(f"portable_{name}_basic_frame"), median_ms(f"tch_{name}_basic_frame")
    print(f"{name}: portable {portable:.2f} ms, tch {tch:.2f} ms, PyTorch eager {torch_ms:.2f} ms; "
          f"portable is {torch_ms / portable:.2f}x PyTorch's speed and {tch / portable:.2f}x tch's; "
          f"tch is {torch_ms / tch:.2f}x PyTorch's")
PY
