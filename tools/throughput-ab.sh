#!/usr/bin/env bash
# Episodes per CPU-second of two `servo` binaries on the map's workload
# (tools/sweep-map.sh's map-31hz sweep: `default`, five laws, 300 s, R_off up
# to 89 deg), measured interleaved A B A B ... on one thread, with the
# instruction count beside the CPU time (the tie-breaker on a noisy machine).
# Then whether the two wrote the same episodes apart from their timing.
# Usage: tools/throughput-ab.sh SERVO_A SERVO_B [ROUNDS=5] [CASES=12] [SEED=11]
# Prints a Markdown table on stdout; the sweeps go to $TMPDIR/throughput-ab.*.
set -euo pipefail
[ $# -ge 2 ] || { sed -n 2,8p "$0" >&2; exit 2; }
a=$1 b=$2 rounds=${3:-5} cases=${4:-12} seed=${5:-11}
for bin in "$a" "$b"; do
    [ -x "$bin" ] || { echo "error: $bin is not an executable servo binary" >&2; exit 2; }
done
command -v perf >/dev/null || { echo "error: perf is needed for the instruction counts (linux-perf)" >&2; exit 2; }
work=$(mktemp -d "${TMPDIR:-/tmp}/throughput-ab.XXXXXX")
workload=(default --runs "$cases" --seed "$seed" --set duration_s=300.0
    --vary 'mount=rotation(0,89)' --vary 'initial.camera=rotation(0,15)'
    --vary 'controller.z_guess_m=uniform(0.35,0.6)'
    --controller 'robust-certified:robust,controller.gains="certified",controller.theta_0_max_deg=ref(mount.angle_deg)+0.5'
    --controller robust-45:robust --controller classic --controller ibvs --controller pbvs)
episodes=$((cases * 5))

# One sweep of the workload by binary $1 into $2; prints "cpu_s instructions".
measure() {
    rm -rf "$2"
    RAYON_NUM_THREADS=1 perf stat -x, -e task-clock,instructions -o "$2.perf" \
        "$1" sweep "${workload[@]}" --out "$2" >/dev/null 2>"$2.log"
    awk -F, '$3 == "task-clock" { cpu = $1 / 1000 } $3 ~ /^instructions/ { ins = $1 }
        END { printf "%.3f %d\n", cpu, ins }' "$2.perf"
}

echo "| round | A CPU s | B CPU s | B/A episodes per CPU-s | A instructions | B instructions | A/B instructions |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
ratios=()
for round in $(seq 1 "$rounds"); do
    read -r cpu_a ins_a < <(measure "$a" "$work/a")
    read -r cpu_b ins_b < <(measure "$b" "$work/b")
    ratio=$(awk -v x="$cpu_a" -v y="$cpu_b" 'BEGIN { printf "%.3f", x / y }')
    ratios+=("$ratio")
    if [ "$ins_a" = 0 ]; then
        printf "| %d | %s | %s | %s | n/a | n/a | n/a |\n" "$round" "$cpu_a" "$cpu_b" "$ratio"
    else
        printf "| %d | %s | %s | %s | %.3e | %.3e | %s |\n" "$round" "$cpu_a" "$cpu_b" "$ratio" \
            "$ins_a" "$ins_b" "$(awk -v x="$ins_a" -v y="$ins_b" 'BEGIN { printf "%.3f", x / y }')"
    fi
done
median=$(printf '%s\n' "${ratios[@]}" | sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }')
simulated() {
    python3 -c 'import json, sys
print(round(sum((json.loads(l).get("summary") or {}).get("sim_time_s", 0) for l in open(sys.argv[1])), 1))' "$1/episodes.jsonl"
}
sim_a=$(simulated "$work/a") sim_b=$(simulated "$work/b")
echo
echo "$episodes episodes a sweep; median B/A episodes per CPU-second: $median"
echo "simulated servo time of a sweep: A $sim_a s, B $sim_b s (the laws' outcomes set the episodes' lengths; per simulated second B/A is the median times $(awk -v x="$sim_a" -v y="$sim_b" 'BEGIN { printf "%.3f", y / x }'))"
# Where the machine has no instruction counter (a VM without a PMU: perf's
# "<not supported>"), callgrind counts them, 50-100x slower: on the first case
# (its episodes' lengths differ between binaries whose outcomes differ).
if [ "$ins_a" = 0 ] && command -v valgrind >/dev/null; then
    counted() {
        rm -rf "$2"
        RAYON_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file="$2.callgrind" \
            "$1" sweep "${workload[@]}" --out "$2" >/dev/null 2>"$2.log" || true
        awk '/^summary:/ { print $2 }' "$2.callgrind"
    }
    workload[2]=1
    ir_a=$(counted "$a" "$work/ca") ir_b=$(counted "$b" "$work/cb")
    echo "instructions of the first case (callgrind; perf has no counter here): A $ir_a, B $ir_b, A/B $(awk -v x="$ir_a" -v y="$ir_b" 'BEGIN { printf "%.3f", x / y }')"
fi
python3 - "$work/a/episodes.jsonl" "$work/b/episodes.jsonl" <<'EOF'
import json, sys
def episodes(path):
    out = {}
    for line in open(path):
        record = json.loads(line)
        summary = record.get("summary")
        if summary:
            for timing in ("teach_wall_time_s", "wall_time_s", "real_time_factor"):
                summary.pop(timing, None)
        out[record["id"]] = (summary, record.get("error"))
    return out
a, b = episodes(sys.argv[1]), episodes(sys.argv[2])
differ = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
schemas = {s["schema"] for s, _ in list(a.values()) + list(b.values()) if s}
print(f"episodes equal apart from the wall-clock fields: {len(a) - len(differ)} of {len(a)}"
      + (f" (summary schemas differ: {', '.join(sorted(schemas))})" if len(schemas) > 1 else "")
      + (f"; differing ids: {differ[:20]}" if differ else ""))
EOF
