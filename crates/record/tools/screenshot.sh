#!/usr/bin/env bash
# Regenerates the docs' Rerun screenshots: records a run, serves it with the
# Rerun web viewer and screenshots that in headless Chromium.
# Needs: `rerun` from the Python rerun-sdk==0.36.3 on PATH (or $RERUN_BIN),
# Debian's `chromium` (or $CHROMIUM), python3 with websocket-client
# (`pip install rerun-sdk==0.36.3 websocket-client`), curl, and optionally
# pngquant to shrink the PNG. Takes 2-4 minutes on 2 cores (software WebGL).
# Env: SERVO_BIN (default `cargo run --release --quiet --`), PYTHON (python3),
# MAX_WAIT (seconds to wait for the viewer to settle, 300).
# Usage: crates/record/tools/screenshot.sh [OUT.png] [TIME_FRACTION] [SCENARIO] [RUN ARGS...]
#   TIME_FRACTION: where to put the time cursor (0.03 = early in the approach; 1 = the end)
#   SCENARIO: a shipped name or a file (default: assets/scenarios/default.toml);
#   RUN ARGS go to `servo run` (e.g. --set robot.file=...).
# The docs' images:
#   docs/recording-default.png   screenshot.sh docs/recording-default.png 0.03
#   docs/recording-rendered.png  screenshot.sh docs/recording-rendered.png 0.5 rendered
#   docs/recording-ur5.png       screenshot.sh docs/recording-ur5.png 0.03 default \
#       --set 'robot.file="UR5.urdf"' --set 'robot.tip_link="tool0"' --set 'robot.package_paths=["DIR"]'
#     with UR5.urdf expanded by `xacro ur_description/urdf/ur5.xacro` from
#     ros-industrial/universal_robot (BSD; `$(find ur_description)` replaced by
#     its path, as pip's xacro has no ROS), DIR the folder holding ur_description.
set -euo pipefail
cd "$(dirname "$0")/../../.."
out="${1:-docs/recording-default.png}"
fraction="${2:-0.03}"
scenario="${3:-assets/scenarios/default.toml}"
shift $(( $# < 3 ? $# : 3 ))
work="$(mktemp -d)"
viewer_pid=""
# `rerun` is a Python wrapper around the viewer binary: own session, killed as a group.
trap '[ -n "$viewer_pid" ] && kill -- "-$viewer_pid" 2>/dev/null; rm -rf "$work"' EXIT
if curl -fs -o /dev/null http://127.0.0.1:9190/; then
    echo "port 9190 is in use (an old viewer?); stop it first" >&2; exit 1
fi

${SERVO_BIN:-cargo run --release --quiet --} run "$scenario" "$@" --rrd "$work/run.rrd" > /dev/null
setsid "${RERUN_BIN:-rerun}" --serve-web --web-viewer-port 9190 --port 9977 "$work/run.rrd" > "$work/viewer.log" 2>&1 &
viewer_pid=$!
for _ in $(seq 60); do curl -fs -o /dev/null http://127.0.0.1:9190/ && break; sleep 0.5; done
"${PYTHON:-python3}" crates/record/tools/cdp_screenshot.py \
    "http://127.0.0.1:9190/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9977%2Fproxy&renderer=webgl" \
    "$out" 1600x1000 "$fraction"
if command -v pngquant > /dev/null; then pngquant --force --skip-if-larger --output "$out" -- "$out" || true; fi
ls -l "$out"
