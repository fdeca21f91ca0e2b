# Sourced by the long-run scripts (tools/sweep-map.sh, tools/sweep-torque.sh):
# `timed NAME CMD...` runs CMD and appends its wall time to $dir/timing.md
# under NAME, a table the script starts when it is new.
timed() {
    local name=$1 start
    shift
    start=$(date +%s)
    echo "== $name: started $(date +%T)"
    "$@"
    printf '| %s | %s | %d s |\n' "$name" "$(date -u +%FT%TZ)" $(($(date +%s) - start)) >>"$dir/timing.md"
}
[ -s "$dir/timing.md" ] || printf '| part | finished | wall time of this invocation |\n| --- | --- | --- |\n' >"$dir/timing.md"
