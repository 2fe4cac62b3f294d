#!/usr/bin/env bash
# Builds the web demo (the GUI compiled to wasm32) into DIST, with the assets it fetches:
#   DIST/index.html                   the page (app/web/index.html)
#   DIST/pkg/deepgoal{.js,_bg.wasm}   wasm-bindgen's output (not through wasm-opt: ARCHITECTURE.md)
#   DIST/assets/demo.zip              a clip of the demo drive (frames $DEMO_FRAMES)
#   DIST/assets/helsinki.osm.pbf      its road map
#   DIST/assets/{lstm,e2e}.f16.safetensors   the shipped weights rounded to f16
#   DIST/sizes.txt                    every file's size raw and gzipped, and the total
# Needs scripts/install-web.sh first. Usage: scripts/build-web.sh [DIST]
# (default: $CARGO_TARGET_DIR/web). Serve DIST over http (e.g. python3 -m http.server).
set -euo pipefail
cd "$(dirname "$0")/.."

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deepgoal-rs/target}"
tools="${WEB_TOOLS:-$HOME/.cache/deepgoal-rs/web-tools}"
dist="${1:-${CARGO_TARGET_DIR}/web}"
# The clip: the demo drive's first junctions (a right turn, then a left) with the approach.
frames="${DEMO_FRAMES:-0..100}"

[[ -x "${tools}/bin/wasm-bindgen" ]] || { echo "${tools}/bin/wasm-bindgen is missing: run scripts/install-web.sh" >&2; exit 1; }

echo "== cargo build --release --target wasm32-unknown-unknown (the web app)"
# SIMD128 (every current browser has it): the gemm crate's wasm kernels need it at compile time.
export CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUSTFLAGS="-C target-feature=+simd128"
cargo build --release -p deepgoal-app --target wasm32-unknown-unknown --no-default-features

staging="$(mktemp -d "${dist%/}.partial.XXXX")"
trap 'rm -rf "${staging}"' EXIT
mkdir -p "${staging}/pkg" "${staging}/assets"

echo "== wasm-bindgen"
"${tools}/bin/wasm-bindgen" --target web --no-typescript --out-dir "${staging}/pkg" --out-name deepgoal \
    "${CARGO_TARGET_DIR}/wasm32-unknown-unknown/release/deepgoal.wasm"

echo "== assets (the native deepgoal binary: zip-drive, convert-weights)"
# The binary as `cargo test --workspace` (the README's test command) builds it: the tests'
# dev-dependencies (egui_kittest) turn on other features of egui, eframe and wgpu, so a plain
# `cargo build -p deepgoal-app` compiles the GUI stack a second time (~10 min on a cold CI run).
cargo test --workspace --no-run
deepgoal="${CARGO_TARGET_DIR}/debug/deepgoal"
"${deepgoal}" zip-drive --drive assets/demo --frames "${frames}" --out "${staging}/assets/demo.zip"
for kind in lstm e2e; do
    "${deepgoal}" convert-weights --in "assets/weights/${kind}.safetensors" --f16 \
        --out "${staging}/assets/${kind}.f16.safetensors"
done
cp assets/maps/helsinki.osm.pbf "${staging}/assets/"
cp app/web/index.html "${staging}/"

(
    cd "${staging}"
    total_raw=0
    total_gz=0
    printf '%-34s %12s %12s\n' file bytes gzip-9
    for f in index.html pkg/deepgoal.js pkg/deepgoal_bg.wasm assets/*; do
        raw=$(stat -c %s "$f")
        gz=$(gzip -9 -c "$f" | wc -c)
        total_raw=$((total_raw + raw))
        total_gz=$((total_gz + gz))
        printf '%-34s %12d %12d\n' "$f" "$raw" "$gz"
    done
    printf '%-34s %12d %12d\n' total "$total_raw" "$total_gz"
    awk -v b="$total_gz" 'BEGIN { printf "transfer size (gzip): %.1f MB\n", b / 1e6 }'
) > "${staging}/sizes.txt"

rm -rf "${dist}"
mv "${staging}" "${dist}"
trap - EXIT
cat "${dist}/sizes.txt"
echo "web demo in ${dist}"
