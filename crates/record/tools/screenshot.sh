#!/usr/bin/env bash
# Regenerates docs/recording-default.png: records the default run, serves it
# with the Rerun web viewer and screenshots that in headless Chromium.
# Needs: the Python rerun-sdk==0.36.3 (`rerun` on PATH), Debian's `chromium`,
# and the Python `websocket-client` package (Chrome DevTools Protocol).
# Usage: crates/record/tools/screenshot.sh [OUT.png] [WAIT_SECONDS]
set -euo pipefail
cd "$(dirname "$0")/../../.."
out="${1:-docs/recording-default.png}"
wait_s="${2:-40}"
work="$(mktemp -d)"
trap 'kill "$viewer_pid" 2>/dev/null || true; rm -rf "$work"' EXIT

cargo run --release --quiet -- run default --rrd "$work/default.rrd" > /dev/null
rerun_bin="$(python3 -c 'import os, rerun_cli; print(os.path.join(os.path.dirname(rerun_cli.__file__), "rerun"))')"
"$rerun_bin" --serve-web --web-viewer-port 9090 --port 9877 "$work/default.rrd" > "$work/viewer.log" 2>&1 &
viewer_pid=$!
sleep 3
python3 crates/record/tools/cdp_screenshot.py \
    "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9877%2Fproxy&renderer=webgl" \
    "$out" "$wait_s" 1600x1000
