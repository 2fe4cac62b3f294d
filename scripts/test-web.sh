#!/usr/bin/env bash
# The browser test of the web demo: serves DIST (scripts/build-web.sh's output) on 127.0.0.1 and
# runs app/web/test.mjs in headless Chromium against it. Screenshots and report.json go to OUT.
# Usage: scripts/test-web.sh [DIST] [OUT]
#   (defaults: $CARGO_TARGET_DIR/web and $CARGO_TARGET_DIR/web-test)
set -euo pipefail
cd "$(dirname "$0")/.."

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deepgoal-rs/target}"
dist="${1:-${CARGO_TARGET_DIR}/web}"
out="${2:-${CARGO_TARGET_DIR}/web-test}"
[[ -f "${dist}/index.html" ]] || { echo "no web build in ${dist}: run scripts/build-web.sh" >&2; exit 1; }

# A free port, then a static server on loopback only.
mkdir -p "$(dirname "${out}")"
port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
python3 -m http.server --bind 127.0.0.1 --directory "${dist}" "${port}" >"${out}.server.log" 2>&1 &
server=$!
trap 'kill "${server}" 2>/dev/null || true' EXIT
for _ in $(seq 50); do
    python3 -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:${port}/index.html')" 2>/dev/null && break
    sleep 0.2
done

mkdir -p "$(dirname "${out}")"
rm -rf "${out}"
node app/web/test.mjs "http://127.0.0.1:${port}" "${out}"
