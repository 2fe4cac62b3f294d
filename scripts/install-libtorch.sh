#!/usr/bin/env bash
# Installs the libtorch that `--features train` (crate tch 0.26) builds against, from PyPI only.
#
# `pip install torch` would pull 4.7 GB of CUDA; libtorch_cpu needs only two small CUDA
# libraries, so this installs torch 2.13.0 with --no-deps plus those two, and builds a
# LIBTORCH folder of symlinks:
#   include -> torch/include
#   lib/    -> libtorch_cpu, libc10, libgomp, libcudart, libcupti, and an empty stub
#              libtorch.so, so tch does not link libtorch_cuda
#   build-version = 2.13.0
#
# With --cuda it installs the same torch version with all its dependencies (the CUDA 13
# libraries, about 4.7 GB), and DIR/lib links every library of torch and of the nvidia
# packages into one folder (no stub: tch then links libtorch_cuda, and `deepgoal reproduce
# --device cuda` trains on the GPU). build-version then reads "2.13.0 cuda".
#
# Usage: scripts/install-libtorch.sh [--cuda] [DIR]    (default: $HOME/.cache/deepgoal-rs/libtorch)
# Then:  LIBTORCH=DIR cargo build --release -p deepgoal-app --features train
# The build scripts give the binaries an rpath to DIR/lib, so they run with no environment.
# Idempotent: a complete DIR of the same build is left as it is; one of the other build is
# replaced (and cargo rebuilds tch against it).
set -euo pipefail

readonly TORCH_VERSION="2.13.0"
readonly CUDA_RUNTIME="nvidia-cuda-runtime==13.0.96.*"
readonly CUDA_CUPTI="nvidia-cuda-cupti==13.0.85.*"

cuda=0
if [[ "${1:-}" == "--cuda" ]]; then
    cuda=1
    shift
fi
case "${1:-}" in
    -*) echo "usage: $0 [--cuda] [DIR]" >&2; exit 2 ;;
esac
dir="${1:-${HOME}/.cache/deepgoal-rs/libtorch}"
build="${TORCH_VERSION}"
if (( cuda )); then
    build="${TORCH_VERSION} cuda"
fi
if [[ -f "${dir}/build-version" && "$(cat "${dir}/build-version")" == "${build}" \
    && -e "${dir}/lib/libtorch_cpu.so" ]]; then
    echo "libtorch ${build} already at ${dir}"
    exit 0
fi

mkdir -p "${dir}"
venv="${dir}/venv"
if [[ ! -x "${venv}/bin/python" ]]; then
    python3 -m venv "${venv}"
fi
if (( cuda )); then
    "${venv}/bin/python" -m pip install --quiet --disable-pip-version-check "torch==${TORCH_VERSION}"
else
    "${venv}/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
        "torch==${TORCH_VERSION}" "${CUDA_RUNTIME}" "${CUDA_CUPTI}"
fi

site="$("${venv}/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
torch_lib="${site}/torch/lib"
[[ -f "${torch_lib}/libtorch_cpu.so" ]] || { echo "no libtorch_cpu.so under ${torch_lib}" >&2; exit 1; }
rm -f "${dir}/build-version"

if (( cuda )); then
    [[ -f "${torch_lib}/libtorch_cuda.so" ]] || { echo "no libtorch_cuda.so under ${torch_lib}: not a CUDA build" >&2; exit 1; }
    rm -rf "${dir}/lib" "${dir}/include"
    mkdir -p "${dir}/lib"
    ln -s "${site}/torch/include" "${dir}/include"
    # One folder holds every library, so each finds the others through its $ORIGIN.
    find "${torch_lib}" "${site}/nvidia" -name 'lib*.so*' \( -type f -o -type l \) -print0 |
        while IFS= read -r -d '' lib; do
            ln -sf "${lib}" "${dir}/lib/$(basename "${lib}")"
        done
    echo "${build}" > "${dir}/build-version.tmp"
    mv "${dir}/build-version.tmp" "${dir}/build-version"
    echo "libtorch ${build} installed at ${dir}"
    echo "build with: LIBTORCH=${dir} cargo build --release -p deepgoal-app --features train"
    exit 0
fi

find_one() { # the first file matching a glob under a folder, or fail naming it
    local found
    found="$(find "$1" -name "$2" -print -quit)"
    [[ -n "${found}" ]] || { echo "no $2 under $1" >&2; exit 1; }
    echo "${found}"
}

rm -rf "${dir}/lib" "${dir}/include"
mkdir -p "${dir}/lib"
ln -s "${site}/torch/include" "${dir}/include"
for lib in libtorch_cpu.so libc10.so; do
    ln -s "${torch_lib}/${lib}" "${dir}/lib/${lib}"
done
gomp="$(find_one "${torch_lib}" 'libgomp*.so*')"
ln -s "${gomp}" "${dir}/lib/$(basename "${gomp}")"
ln -s "$(find_one "${site}/nvidia" 'libcudart.so.13')" "${dir}/lib/libcudart.so.13"
ln -s "$(find_one "${site}/nvidia" 'libcupti.so.13')" "${dir}/lib/libcupti.so.13"

stub="$(mktemp -d)"
trap 'rm -rf "${stub}"' EXIT
: > "${stub}/stub.c"
gcc -shared -o "${dir}/lib/libtorch.so" "${stub}/stub.c"

echo "${build}" > "${dir}/build-version.tmp"
mv "${dir}/build-version.tmp" "${dir}/build-version"
echo "libtorch ${build} installed at ${dir}"
echo "build with: LIBTORCH=${dir} cargo build --release -p deepgoal-app --features train"
