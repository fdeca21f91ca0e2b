#!/usr/bin/env bash
# The robustness map of docs/sweep-map.md, from laws tuned by one procedure
# (issue 20, "the map, redrawn"):
#  1. `servo tune` of each law on the map's distribution (R_off uniform in
#     [0, 89] deg about a random axis, the start turned up to 15 deg, the depth
#     guess in [0.35, 0.6] m, 0.3 px, 31.25 Hz, DURATION s), each with the same
#     budget of training episodes; the tuned layers are copied to assets/tuned/;
#  2. the held-out map: CASES_31 cases at 31.25 Hz and CASES_125 at 125 Hz
#     (seeds no tuning used), every law tuned and untuned side by side, with
#     the certified robust law (untuned, with the mount's own bound and with
#     robust-45's) for reference;
#  3. soft-servos, the latency sweep and the calibration table with the tuned
#     gains, at the map's duration;
#  4. the reports, sweep.json and episodes.parquet of each into docs/.
# Every part resumes where it stopped: run the same command again. Each part's
# wall time is appended to SWEEPS_DIR/timing.md.
# Usage: tools/sweep-map.sh [SWEEPS_DIR]   (default: sweeps/)
# Env: SERVO (default `cargo run --release --quiet --`), and for a smoke run
# BUDGET (2000), CANDIDATES (16), TUNE_HOLDOUT (200), CASES_31 (1000),
# CASES_125 (500), CASES_SOFT (200), CASES_LATENCY (200), CASES_CAL (400),
# DURATION (300), TEACH (3000), DOCS (docs), ASSETS (assets/tuned).
set -euo pipefail
cd "$(dirname "$0")/.."
servo=${SERVO:-cargo run --release --quiet --}
dir="${1:-sweeps}"
budget=${BUDGET:-2000} candidates=${CANDIDATES:-16} tune_holdout=${TUNE_HOLDOUT:-200}
cases_31=${CASES_31:-1000} cases_125=${CASES_125:-500} cases_soft=${CASES_SOFT:-200}
cases_latency=${CASES_LATENCY:-200} cases_cal=${CASES_CAL:-400}
duration=${DURATION:-300} docs=${DOCS:-docs} assets=${ASSETS:-assets/tuned}
mkdir -p "$dir" "$assets"

# shellcheck source=tools/timing.sh
. tools/timing.sh

map_vary=(--vary 'mount=rotation(0,89)' --vary 'initial.camera=rotation(0,15)'
    --vary 'controller.z_guess_m=uniform(0.35,0.6)')
# The taught image averages TEACH frames (`default`: 300): its noise is a bias
# of the whole run and the larger part of what the measured convergence rule
# can resolve (DESIGN.md, "The convergence rule"); 3000 frames let the rule
# confirm most of the truly converged runs (docs/sweep-map.md, "Settings").
teach=(--set "teach_frames=${TEACH:-3000}")
certified='robust-certified:robust,controller.gains="certified",controller.theta_0_max_deg=ref(mount.angle_deg)+0.5'
# The certified gains at robust-45's bound: issue 21's velocity-level targets
# compare them with the tuned robust-45 on the same cases.
certified_45='robust-certified-45:robust,controller.gains="certified",controller.theta_0_max_deg=45.0'
# label, untuned spec, tuned keys and ranges
laws=(robust-45 robust-oracle classic ibvs pbvs)
declare -A spec=(
    [robust-45]='robust-45:robust,controller.theta_0_max_deg=45.0'
    [robust-oracle]='robust-oracle:robust,controller.theta_0_max_deg=ref(mount.angle_deg)+0.5'
    [classic]='classic:classic' [ibvs]='ibvs:ibvs' [pbvs]='pbvs:pbvs')
# k_n1 must exceed 1 / (4 cos^2(theta_0_max) k_w) (the law's check): up to 10 at
# 45 deg with k_w = 0.05, and 1.3e4 at 89.5 deg with k_w = 0.05 (the oracle's
# bound at the widest sampled angle; a candidate the check refuses on a case
# fails that case).
gains=(--tune controller.k_v=0.05..3 --tune controller.k_w=0.05..3)
declare -A k_n1=([robust-45]="controller.k_n1=1..100" [robust-oracle]="controller.k_n1=1..20000")

# 1. Tuning, one law at a time (each on all cores).
for law in "${laws[@]}"; do
    ranges=("${gains[@]}")
    [ -z "${k_n1[$law]:-}" ] || ranges+=(--tune "${k_n1[$law]}")
    timed "tune $law" $servo tune default --controller "${spec[$law]}" "${ranges[@]}" \
        --set "duration_s=$duration" "${teach[@]}" "${map_vary[@]}" --budget "$budget" \
        --candidates "$candidates" --seed 101 --holdout "$tune_holdout" --out "$dir/tune-$law"
    cp "$dir/tune-$law/tuned.toml" "$assets/$law.toml"
    cp "$dir/tune-$law/report.md" "$assets/$law-report.md"
done

# A law's tuned spec: its untuned spec relabelled, with the chosen gains.
tuned() {
    python3 - "$dir/tune-$1/tuned.toml" "${spec[$1]}" <<'EOF'
import sys, tomllib
gains = tomllib.load(open(sys.argv[1], "rb"))["controller"]
label, rest = sys.argv[2].split(":", 1)
chosen = [f"controller.{k}={v!r}" for k, v in gains.items() if k.startswith("k_")]
print(f"{label}-tuned:{rest}," + ",".join(chosen))
EOF
}
contest=(--controller "$certified" --controller "$certified_45")
for law in "${laws[@]}"; do contest+=(--controller "${spec[$law]}" --controller "$(tuned "$law")"); done
tuned_only=()
for law in "${laws[@]}"; do tuned_only+=(--controller "$(tuned "$law")"); done

# 2-3. The held-out sweeps.
sweep() { local name=$1; shift; timed "sweep $name" $servo sweep "$@" --out "$dir/$name"; }
common=(--set "duration_s=$duration" "${teach[@]}" "${map_vary[@]}")
sweep map-31hz default --runs "$cases_31" --seed 1 "${common[@]}" "${contest[@]}"
sweep map-125hz default --runs "$cases_125" --seed 2 --set camera.rate_hz=125.0 "${common[@]}" "${contest[@]}"
sweep map-soft soft-servos --runs "$cases_soft" --seed 3 "${common[@]}" --controller "$certified" \
    --controller "$certified_45" "${tuned_only[@]}"
# The real delay and the delay the certificate assumes, varied apart.
sweep map-latency default --runs "$cases_latency" --seed 5 "${common[@]}" \
    --vary 'camera.latency_frames=choice(0,1,2)' \
    --vary 'controller.certify_latency_frames=choice(0,1,2)' \
    --controller "$certified" --controller "$certified_45" "${tuned_only[@]}"
sweep calibration default --runs "$cases_cal" --seed 4 --set "duration_s=$duration" "${teach[@]}" \
    --set 'vision.believed.distortion=[0.0,0.0,0.0,0.0,0.0]' \
    --vary 'vision.believed.fx_px=choice(800.0,820.0,840.0,860.0,880.0)' \
    --vary 'vision.believed.fy_px=ref(vision.believed.fx_px)' \
    --vary 'camera.distortion=choice([0.0,0.0,0.0,0.0,0.0],[-0.1,0.0,0.0,0.0,0.0],[-0.2,0.0,0.0,0.0,0.0],[-0.3,0.0,0.0,0.0,0.0])' \
    --vary 'mount=rotation(0,40)' --vary 'initial.camera=rotation(0,15)' \
    --vary 'controller.z_guess_m=uniform(0.35,0.6)' "${tuned_only[@]}"
echo "== sweeps done $(date +%T)"

# 4. Reports.
report() {
    local name=$1 out=$2; shift 2
    mkdir -p "$out"
    $servo report "$dir/$name" --out "$out" "$@"
    cp "$dir/$name/sweep.json" "$dir/$name/episodes.parquet" "$out/"
}
# Paired comparisons, case by case: each tuned law against robust-45 tuned,
# and the certified gains against it; on the held-out maps also each law
# tuned against untuned.
between=()
for law in robust-oracle classic ibvs pbvs; do between+=(--pair "robust-45-tuned,$law-tuned"); done
between+=(--pair robust-45-tuned,robust-certified-45 --pair robust-oracle-tuned,robust-certified)
untuned=()
for law in "${laws[@]}"; do untuned+=(--pair "$law,$law-tuned"); done
report map-31hz "$docs/sweep-map-31hz" "${between[@]}" "${untuned[@]}"
report map-125hz "$docs/sweep-map-125hz" "${between[@]}" "${untuned[@]}"
report map-soft "$docs/sweep-map-soft" "${between[@]}"
report map-latency "$docs/sweep-map-latency" "${between[@]}"
report calibration "$docs/sweep-calibration" --cross vision.believed.fx_px,camera.distortion.0 \
    "${between[@]:0:8}"
cp "$dir/timing.md" "$docs/sweep-map-timing.md"
