#!/usr/bin/env bash
# Screenshot of the real GUI window under Xvfb (software Vulkan: Mesa's lavapipe).
# Usage: scripts/gui-screenshot.sh OUT.png [SECONDS] [deepgoal args...]
# Needs xvfb, imagemagick and mesa-vulkan-drivers (Debian packages); the deepgoal binary is
# taken from $DEEPGOAL_BIN or built with cargo.
set -euo pipefail
out=${1:?usage: gui-screenshot.sh OUT.png [SECONDS] [ARGS...]}
wait_s=${2:-30}
shift $(( $# >= 2 ? 2 : 1 ))
bin=${DEEPGOAL_BIN:-}
if [[ -z "$bin" ]]; then
  cargo build --release -p deepgoal-app
  bin="${CARGO_TARGET_DIR:-target}/release/deepgoal"
fi
home=$(mktemp -d)
export XDG_RUNTIME_DIR="$home/run"
mkdir -m 700 -p "$XDG_RUNTIME_DIR"
out_abs=$(realpath -m "$out")
HOME="$home" xvfb-run -a -s "-screen 0 1400x860x24" bash -c "
  \"$bin\" $* &
  pid=\$!
  sleep $wait_s
  import -window root \"$out_abs\"
  kill \$pid
"
rm -rf "$home"
echo "wrote $out"
