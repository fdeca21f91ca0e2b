#!/usr/bin/env bash
# The torque-interface table of docs/sweep-torque.md (issue 21, item 5): the
# velocity interface, computed torque and the robust law's backstepping (the
# torque laws also with integral action, L = 10 /s), each
# tuned by `servo tune` with the same budget on the nominal arm, then judged
# by the true pose on held-out cases against believed-model error (masses and
# inertias scaled 1.0, 1.1, 1.3) and a payload the model does not know (0, 1,
# 3 kg, 10 cm below the flange).
#  1. `servo tune` of each interface: k_v, k_w and k_n1 of the robust law on
#     `default`'s scene with the mount turned up to 45 deg (the law's bound)
#     and the start up to 15 deg, 60 s episodes; backstepping also tunes its
#     coupling damping k_d (a candidate its proof refuses fails every case);
#  2. one held-out sweep per cell, CASES cases (seeds no tuning used), the
#     three tuned interfaces on each case;
#  3. tools/torque-table.py writes the table into DOCS/table.md.
# Every part resumes where it stopped: run the same command again. Each
# part's wall time is appended to DIR/timing.md.
# Usage: tools/sweep-torque.sh [DIR]   (default: sweeps/torque)
# Env: SERVO (default `cargo run --release --quiet --`), BUDGET (200),
# CANDIDATES (8), TUNE_HOLDOUT (100), CASES (200), DOCS (docs/sweep-torque).
set -euo pipefail
cd "$(dirname "$0")/.."
servo=${SERVO:-cargo run --release --quiet --}
dir="${1:-sweeps/torque}"
budget=${BUDGET:-200} candidates=${CANDIDATES:-8} tune_holdout=${TUNE_HOLDOUT:-100}
cases=${CASES:-200} docs=${DOCS:-docs/sweep-torque}
mkdir -p "$dir" "$docs"

# shellcheck source=tools/timing.sh
. tools/timing.sh

vary=(--vary 'mount=rotation(0,45)' --vary 'initial.camera=rotation(0,15)')
laws=(velocity computed-torque backstepping computed-torque-integral backstepping-integral)
integral='torque.integral_gain_per_s=10.0'
declare -A spec=(
    [velocity]='velocity:robust'
    [computed-torque]='computed-torque:robust,mode="torque",torque.law="computed-torque"'
    [backstepping]='backstepping:robust,mode="torque",torque.law="backstepping",torque.energy_scale_j=0.002'
    [computed-torque-integral]="computed-torque-integral:robust,mode=\"torque\",torque.law=\"computed-torque\",$integral"
    [backstepping-integral]="backstepping-integral:robust,mode=\"torque\",torque.law=\"backstepping\",torque.energy_scale_j=0.002,$integral"
)
gains=(--tune controller.k_v=0.05..3 --tune controller.k_w=0.05..3 --tune controller.k_n1=1..100)
declare -A extra=([backstepping]="torque.coupling_damping_s=2..200"
    [backstepping-integral]="torque.coupling_damping_s=2..200")

for law in "${laws[@]}"; do
    ranges=("${gains[@]}")
    [ -z "${extra[$law]:-}" ] || ranges+=(--tune "${extra[$law]}")
    timed "tune $law" $servo tune default --controller "${spec[$law]}" "${ranges[@]}" \
        "${vary[@]}" --budget "$budget" --candidates "$candidates" --seed 201 \
        --holdout "$tune_holdout" --out "$dir/tune-$law"
    cp "$dir/tune-$law/tuned.toml" "$docs/$law-tuned.toml"
    cp "$dir/tune-$law/report.md" "$docs/$law-tune-report.md"
done

# A law's tuned spec: its spec with the chosen gains.
tuned() {
    python3 - "$dir/tune-$1/tuned.toml" "${spec[$1]}" <<'PY'
import sys, tomllib
layer = tomllib.load(open(sys.argv[1], "rb"))
chosen = [f"controller.{k}={v!r}" for k, v in layer["controller"].items() if k.startswith("k_")]
chosen += [f"torque.{k}={v!r}" for k, v in layer.get("torque", {}).items() if k == "coupling_damping_s"]
label, rest = sys.argv[2].split(":", 1)
# The tuned value replaces the spec's own setting of a key.
keys = {c.split("=", 1)[0] for c in chosen}
kept = [p for p in rest.split(",") if p.split("=", 1)[0] not in keys]
print(f"{label}:" + ",".join(kept + chosen))
PY
}
contest=()
for law in "${laws[@]}"; do contest+=(--controller "$(tuned "$law")"); done

for error in 0 10 30; do
    scale=$(python3 -c "print(1 + $error / 100)")
    for payload in 0 1 3; do
        timed "cell error $error% payload $payload kg" $servo sweep default --runs "$cases" \
            --seed $((301 + error * 10 + payload)) "${vary[@]}" \
            --set "dynamics.believed.mass_scale=$scale" \
            --set "dynamics.believed.inertia_scale=$scale" \
            --set "payload.mass_kg=$payload.0" --set 'payload.offset_m=[0.0,0.0,0.1]' \
            --set 'dynamics.believed.payload_mass_kg=0.0' \
            "${contest[@]}" --out "$dir/cell-e$error-p$payload"
    done
done
python3 tools/torque-table.py "$dir" >"$docs/table.md"
cp "$dir/timing.md" "$docs/timing.md"
echo "== done $(date +%T)"
