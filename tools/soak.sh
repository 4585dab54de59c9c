#!/usr/bin/env bash
# Runs the multi-process tests (the `group::` and `faults::` tests of the
# integration binary) N times in a row, with a CPU hog (a busy loop at normal
# priority) on every core beside them, and says how each run went. A flaky
# test is a defect: this is how to find one before CI does.
#
#   tools/soak.sh                  20 debug runs with the hog
#   tools/soak.sh -n 5 --release   5 release runs
#   tools/soak.sh --no-hog         without the hog
#   tools/soak.sh -- faults::      only the fault tests (test-name filters
#                                  after --, as the test binary takes them)
#
# One line per run (exit code, seconds, result, failed tests); the logs of
# failed runs are kept in the log directory (default: a new one under /tmp).
# Exits 1 if any run failed, 2 on bad arguments or a failed build.
set -uo pipefail

runs=20
profile=debug
hog=1
logs=""
filters=()

usage() {
    sed -n '2,16p' "$0" | sed 's/^# \{0,1\}//'
}

while [ $# -gt 0 ]; do
    case "$1" in
        -n) runs="${2:-}"; shift 2 ;;
        --release) profile=release; shift ;;
        --no-hog) hog=0; shift ;;
        --logs) logs="${2:-}"; shift 2 ;;
        -h|--help) usage; exit 0 ;;
        --) shift; filters=("$@"); break ;;
        *) echo "soak: unknown argument ${1@Q} (see --help)" >&2; exit 2 ;;
    esac
done
if ! [[ "$runs" =~ ^[1-9][0-9]*$ ]]; then
    echo "soak: -n needs a positive whole number, got ${runs@Q}" >&2
    exit 2
fi
[ ${#filters[@]} -eq 0 ] && filters=(group:: faults::)

cd "$(dirname "$0")/.."
flags=()
[ "$profile" = release ] && flags=(--release)

echo "soak: building the workspace ($profile)" >&2
if ! cargo build --workspace --bins "${flags[@]}" -q; then
    echo "soak: the build failed" >&2
    exit 2
fi
bin=$(cargo test -p vm-tests --test integration --no-run "${flags[@]}" 2>&1 |
    grep -o "([^()]*/deps/integration-[0-9a-f]*)" | tr -d '()' | tail -1)
if [ -z "$bin" ] || [ ! -x "$bin" ]; then
    echo "soak: could not find the integration test binary" >&2
    exit 2
fi

[ -z "$logs" ] && logs=$(mktemp -d /tmp/vm-soak.XXXXXX)
mkdir -p "$logs"

hogs=()
stop_hogs() {
    for p in "${hogs[@]}"; do kill "$p" 2>/dev/null; done
}
trap stop_hogs EXIT
if [ "$hog" = 1 ]; then
    for _ in $(seq "$(nproc)"); do
        (while :; do :; done) &
        hogs+=($!)
    done
fi

cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')
if [ "$(id -u)" = 0 ]; then sched="members under SCHED_FIFO (root)"; else sched="members under normal scheduling (not root)"; fi
echo "soak: $runs runs of ${filters[*]} ($profile) on $(nproc) x $cpu; $sched; hog on $([ "$hog" = 1 ] && echo "every core" || echo "no core"); logs in $logs"

failed=0
total=0
for k in $(seq "$runs"); do
    log="$logs/run-$k.log"
    t0=$(date +%s)
    timeout 1200 "$bin" "${filters[@]}" > "$log" 2>&1
    rc=$?
    secs=$(( $(date +%s) - t0 ))
    total=$(( total + secs ))
    result=$(grep -m1 "^test result" "$log" | sed 's/; finished in.*//')
    bad=$(grep -E "^test .* FAILED$" "$log" | sed 's/^test //; s/ \.\.\. FAILED$//' | tr '\n' ' ')
    echo "run $k: exit $rc, ${secs} s, ${result:-no result} ${bad:+failed: $bad}"
    if [ "$rc" != 0 ]; then
        failed=$(( failed + 1 ))
        grep -A3 "panicked at" "$log" | head -8 | sed 's/^/    /'
    else
        rm -f "$log"
    fi
done
echo "soak: $(( runs - failed )) of $runs runs passed ($profile, ${total} s in all)"
[ "$failed" = 0 ]
