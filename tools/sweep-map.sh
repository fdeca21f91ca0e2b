#!/usr/bin/env bash
# Regenerates the robustness map and the calibration table of docs/sweep-map.md:
# five sweeps (9 500 + 1 600 episodes), then their reports, sweep.json and
# episodes.parquet into docs/sweep-map-{31hz,125hz,soft,latency}/ and docs/sweep-calibration/.
# Usage: tools/sweep-map.sh [SWEEPS_DIR]   (default: sweeps/; a stopped run resumes)
# Env: SERVO (default `cargo run --release --quiet --`).
# Took 50 min of wall time on the 2-core development VM (docs/sweep-map.md).
set -euo pipefail
cd "$(dirname "$0")/.."
servo=${SERVO:-cargo run --release --quiet --}
dir="${1:-sweeps}"
# The five laws of every map sweep, and the varied axes.
common=(--set duration_s=300.0
    --vary 'mount=rotation(0,89)' --vary 'initial.camera=rotation(0,15)'
    --vary 'controller.z_guess_m=uniform(0.35,0.6)'
    --controller 'robust-certified:robust,controller.gains="certified",controller.theta_0_max_deg=ref(mount.angle_deg)+0.5'
    --controller robust-45:robust --controller classic --controller ibvs --controller pbvs)
sweep() { local name=$1; shift; echo "== $name: started $(date +%T)"; $servo sweep "$@" --out "$dir/$name"; }
sweep map-31hz default --runs 1000 --seed 1 "${common[@]}"
sweep map-125hz default --runs 500 --seed 2 --set camera.rate_hz=125.0 "${common[@]}"
sweep map-soft soft-servos --runs 200 --seed 3 "${common[@]}"
sweep map-latency default --runs 200 --seed 5 "${common[@]}" --vary 'camera.latency_frames=choice(0,1,2)'
sweep calibration default --runs 400 --seed 4 \
    --set 'vision.believed.distortion=[0.0,0.0,0.0,0.0,0.0]' \
    --vary 'vision.believed.fx_px=choice(800.0,820.0,840.0,860.0,880.0)' \
    --vary 'vision.believed.fy_px=ref(vision.believed.fx_px)' \
    --vary 'camera.distortion=choice([0.0,0.0,0.0,0.0,0.0],[-0.1,0.0,0.0,0.0,0.0],[-0.2,0.0,0.0,0.0,0.0],[-0.3,0.0,0.0,0.0,0.0])' \
    --vary 'mount=rotation(0,40)' --vary 'initial.camera=rotation(0,15)' \
    --controller robust --controller 'classic,controller.z_guess_m=0.45' \
    --controller 'ibvs,controller.z_guess_m=0.45' --controller 'pbvs,controller.z_guess_m=0.45'
echo "== sweeps done $(date +%T)"
report() {
    local name=$1 out=$2; shift 2
    $servo report "$dir/$name" --out "$out" "$@"
    cp "$dir/$name/sweep.json" "$dir/$name/episodes.parquet" "$out/"
}
report map-31hz docs/sweep-map-31hz
report map-125hz docs/sweep-map-125hz
report map-soft docs/sweep-map-soft
report map-latency docs/sweep-map-latency
report calibration docs/sweep-calibration --cross vision.believed.fx_px,camera.distortion.0
