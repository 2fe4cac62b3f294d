#!/usr/bin/env bash
# Installs the web toolchain of the browser build, from the registries this machine kind reaches
# (each choice measured on this project's machine kind):
#   - rustup's wasm32-unknown-unknown target;
#   - wasm-bindgen-cli from crates.io, at exactly the wasm-bindgen version in Cargo.lock
#     (no --locked: a version it pins is missing from the registry mirror);
#   - npm `playwright-core` and Debian's `chromium` for the browser test.
#
# Usage: scripts/install-web.sh [DIR]   (default: $HOME/.cache/deepgoal-rs/web-tools)
# Idempotent: what is already there at the right version is kept.
set -euo pipefail
cd "$(dirname "$0")/.."

readonly PLAYWRIGHT_VERSION="1.66.0"

dir="${1:-${HOME}/.cache/deepgoal-rs/web-tools}"
mkdir -p "${dir}/bin"

if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
    echo "== rustup target add wasm32-unknown-unknown"
    rustup target add wasm32-unknown-unknown
fi

bindgen_version="$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)"
[[ -n "${bindgen_version}" ]] || { echo "no wasm-bindgen in Cargo.lock" >&2; exit 1; }
if [[ "$("${dir}/bin/wasm-bindgen" --version 2>/dev/null)" != "wasm-bindgen ${bindgen_version}" ]]; then
    echo "== cargo install wasm-bindgen-cli ${bindgen_version} (about 5 minutes)"
    cargo install --quiet --root "${dir}" --force wasm-bindgen-cli --version "=${bindgen_version}"
fi

if [[ "$(node -p "require('${dir}/node_modules/playwright-core/package.json').version" 2>/dev/null)" != "${PLAYWRIGHT_VERSION}" ]]; then
    echo "== npm install playwright-core@${PLAYWRIGHT_VERSION}"
    (cd "${dir}" && [[ -f package.json ]] || echo '{"private": true}' > "${dir}/package.json")
    npm install --prefix "${dir}" --no-audit --no-fund --silent "playwright-core@${PLAYWRIGHT_VERSION}"
fi

if [[ ! -x /usr/bin/chromium ]]; then
    echo "== apt-get install chromium"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium
fi

echo "web tools in ${dir}: $("${dir}/bin/wasm-bindgen" --version), $(/usr/bin/chromium --version)"
