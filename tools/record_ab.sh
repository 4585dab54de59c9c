#!/usr/bin/env bash
# What the recorder costs the loop, on and off within one run. A `random`
# group runs without `--record`; this script runs a recorder beside it (the
# same binary, arguments, environment and CPUs as `--record` gives it) and
# switches it on and off in windows of W seconds, ordered on-off-off-on in
# each of N blocks, so that a host whose speed drifts weighs on both sides
# alike. Two ways to switch it:
#
#   --mode attach  (default) start a recorder, and stop it (SIGTERM: its
#                  ports close): "off" is the group without a recorder. The
#                  first --skip seconds of each window are left out (the
#                  ports opening or closing).
#   --mode pause   one recorder for the whole run, stopped (SIGSTOP) and
#                  continued (SIGCONT): "off" keeps its subscribers but does
#                  none of its work, so this measures the work (its copies,
#                  PNGs and writes on the other CPU) apart from the ports;
#                  the switch is instant, so windows can be 1 s and a pair
#                  of neighbouring seconds shares the host's state.
#
# From the group's status line, one a second, it prints each side's median
# of the per-second e2e p50 and p99, their ratios with a 95 % interval (the
# blocks resampled), the per-block ratios, the misses, and what the
# recorders kept; release build, the CPU model named.
#
#   tools/record_ab.sh                        3 blocks of 4 windows of 10 s
#   tools/record_ab.sh -n 6 -w 5              6 blocks of 4 windows of 5 s
#   tools/record_ab.sh --mode pause -n 150 -w 1   10 minutes, 1 s windows
#
# Options: --mode, -n blocks, -w window seconds, --skip seconds left out
# after each switch (attach: 1, pause: 0), --seed (1), --period-us,
# --frame-every (the config's), --out directory (a new one under /tmp),
# --keep (keep the MCAP files; they are removed otherwise, about 3 MB a
# second of recording). Exits 2 on bad arguments or a failed build, 1 if
# the run or a recorder failed.
set -uo pipefail

mode=attach
blocks=3
window=10
skip=""
seed=1
period=""
frame_every=""
out=""
keep=0

usage() {
    sed -n '2,35p' "$0" | sed 's/^# \{0,1\}//'
}
die() { echo "record_ab.sh: $*" >&2; exit 2; }

while [ $# -gt 0 ]; do
    case "$1" in
        --mode) mode="${2:-}"; shift 2 ;;
        -n) blocks="${2:-}"; shift 2 ;;
        -w) window="${2:-}"; shift 2 ;;
        --skip) skip="${2:-}"; shift 2 ;;
        --seed) seed="${2:-}"; shift 2 ;;
        --period-us) period="${2:-}"; shift 2 ;;
        --frame-every) frame_every="${2:-}"; shift 2 ;;
        --out) out="${2:-}"; shift 2 ;;
        --keep) keep=1; shift ;;
        -h|--help) usage; exit 0 ;;
        *) die "unknown argument ${1@Q} (see --help)" ;;
    esac
done
for v in "$blocks" "$window" "$seed"; do
    [[ "$v" =~ ^[0-9]+$ && "$v" -gt 0 ]] || die "${v@Q}: a positive whole number is needed"
done
case "$mode" in attach) : "${skip:=1}" ;; pause) : "${skip:=0}" ;; *) die "--mode ${mode@Q}: attach or pause" ;; esac
[[ "$skip" =~ ^[0-9]+$ ]] || die "--skip ${skip@Q}: whole seconds"
[ "$skip" -lt "$window" ] || die "--skip $skip leaves nothing of a $window s window"
[ -z "$period" ] || [[ "$period" =~ ^[0-9]+$ ]] || die "--period-us ${period@Q}: whole µs"
[ -z "$frame_every" ] || [[ "$frame_every" =~ ^[0-9]+$ ]] || die "--frame-every ${frame_every@Q}: a whole number"

cd "$(dirname "$0")/.." || exit 2
cargo build --release -q --workspace --bins || die "the build failed"
maps=out/maps.vmmap
if [ ! -f "$maps" ]; then
    mkdir -p out
    ./target/release/visuomotor train --seed 1 --out "$maps" > /dev/null || die "training $maps failed"
fi
[ -n "$out" ] || out=$(mktemp -d /tmp/vm-record-ab.XXXXXX)
mkdir -p "$out"

windows=$(( 4 * blocks ))
# Warm-up (attach: one window, off; pause: 5 s, the recorder started at
# its beginning), the windows, and a few seconds to spare.
if [ "$mode" = attach ]; then warm=$window; else warm=5; fi
duration=$(( warm + windows * window + 3 ))
prefix="vmab_$$_"
args=(run --scenario random --seed "$seed" --duration-s "$duration" --maps "$maps"
      --no-figures --report "$out/report.json" --ipc-prefix "$prefix")
[ -z "$period" ] || args+=(--period-us "$period")
log="$out/run.log"
./target/release/supervisor "${args[@]}" > "$out/run.out" 2> "$log" &
sup=$!

rec=""
cleanup() {
    [ -n "$rec" ] && kill -CONT "$rec" 2>/dev/null && kill "$rec" 2>/dev/null
    kill "$sup" 2>/dev/null
}
trap cleanup EXIT

lines() { grep -cE '^\[ *[0-9]+ s\] ' "$log" 2>/dev/null || true; }
wait_lines() {
    while [ "$(lines)" -lt "$1" ]; do
        kill -0 "$sup" 2>/dev/null || { echo "record_ab.sh: the run ended early (see $log)" >&2; exit 1; }
        sleep 0.02
    done
}

# The members' environment, from the servo once it is up.
wait_lines 1
servo=$(pgrep -f -n "servo_sim.*" -P "$sup" || true)
[ -n "$servo" ] || { echo "record_ab.sh: no servo under the supervisor" >&2; exit 1; }
env_vars=()
while IFS= read -r -d '' kv; do
    case "$kv" in
        VM_IPC_PREFIX=*|VM_IPC_ROOT=*|VM_RUN_ID=*|VM_PERIOD_US=*|VM_RENDER_AHEAD=*|VM_IOX2_CONFIG=*) env_vars+=("$kv") ;;
    esac
done < "/proc/$servo/environ"
cpus=$(taskset -pc "$sup" | sed 's/.*: //')

cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')
echo "record_ab.sh: $blocks blocks of on-off-off-on, $window s windows (the first $skip s of each left out), random seed $seed, $(nproc) x $cpu, recorder on CPUs $cpus; output in $out" >&2

start_recorder() { # $1: the file's name
    rargs=(--config config/default.toml --maps "$maps" --out "$out/$1.mcap"
           --stats "$out/$1.stats.json" --meta scenario=random --meta "seed=$seed")
    [ -z "$frame_every" ] || rargs+=(--frame-every "$frame_every")
    env -i "PATH=$PATH" "${env_vars[@]}" taskset -c "$cpus" \
        ./target/release/recorder "${rargs[@]}" 2> "$out/$1.log" &
    rec=$!
}
stop_recorder() { # $1: which, for the message
    kill -CONT "$rec" 2>/dev/null
    kill -TERM "$rec"
    wait "$rec" || { echo "record_ab.sh: the recorder of $1 failed (see $out)" >&2; exit 1; }
    rec=""
}

[ "$mode" = pause ] && start_recorder run
states=""
for k in $(seq 0 $(( windows - 1 ))); do
    case $(( k % 4 )) in 0|3) on=1 ;; *) on=0 ;; esac
    prev=${states: -1}
    states+="$on"
    wait_lines $(( warm + k * window ))
    if [ "$mode" = attach ]; then
        if [ "$on" = 1 ] && [ -z "$rec" ]; then
            start_recorder "w$k"
        elif [ "$on" = 0 ] && [ -n "$rec" ]; then
            stop_recorder "window $(( k - 1 ))"
        fi
    elif [ "$on" != "$prev" ]; then
        if [ "$on" = 1 ]; then kill -CONT "$rec"; else kill -STOP "$rec"; fi
    fi
done
wait_lines $(( warm + windows * window ))
[ -z "$rec" ] || stop_recorder "the last window"
wait "$sup"
rc=$?
trap - EXIT
[ "$rc" = 0 ] || { echo "record_ab.sh: the run exited $rc (see $log)" >&2; exit 1; }

python3 - "$out" "$window" "$skip" "$states" "$cpu" "$(nproc)" "$warm" "$mode" <<'PY'
import glob, json, random, re, statistics as st, sys
d, w, skip, states, cpu, cores, warm, mode = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5], sys.argv[6], int(sys.argv[7]), sys.argv[8]
pat = re.compile(r"^\[ *\d+ s\] (\d+) cycles, (\d+) missed; e2e p50 (\d+) p99 (\d+) max (\d+)")
secs = [tuple(map(int, m.groups())) for m in map(pat.match, open(f"{d}/run.log")) if m]
side = {0: [], 1: []}
per_window = []
for k, s in enumerate(states):
    lo = warm + k * w + skip  # line index (0-based) of the window's first kept second
    hi = warm + (k + 1) * w
    kept = secs[lo:hi]
    side[int(s)].extend(kept)
    per_window.append((int(s), kept))
def summary(rows):
    return {
        "seconds": len(rows),
        "p50_us": st.median(r[2] for r in rows),
        "p99_us": st.median(r[3] for r in rows),
        "cycles": sum(r[0] for r in rows),
        "misses": sum(r[1] for r in rows),
    }
off, on = summary(side[0]), summary(side[1])
# Per block: its on seconds' median over its off seconds', p50 and p99.
nb = len(states) // 4
blk = [([r for s, rows in per_window[4 * b:4 * b + 4] if s for r in rows],
        [r for s, rows in per_window[4 * b:4 * b + 4] if not s for r in rows]) for b in range(nb)]
blocks = [tuple(st.median(r[i] for r in a) / st.median(r[i] for r in o) for i in (2, 3)) for a, o in blk]
def ratio_of_medians(bs, i):
    a = [r[i] for b in bs for r in blk[b][0]]
    o = [r[i] for b in bs for r in blk[b][1]]
    return st.median(a) / st.median(o)
def median_of_ratios(bs, i):
    return st.median(blocks[b][i - 2] for b in bs)
# 95 % intervals: the blocks resampled with replacement (a fixed seed).
rng = random.Random(1)
boot = [[rng.randrange(nb) for _ in range(nb)] for _ in range(2000)]
def interval(f, i):
    xs = sorted(f(bs, i) for bs in boot)
    return xs[len(xs) // 40], xs[len(xs) - 1 - len(xs) // 40]
stats = {}
for name, f in (("ratio_of_medians", ratio_of_medians), ("median_of_block_ratios", median_of_ratios)):
    for i, q in ((2, "p50"), (3, "p99")):
        lo, hi = interval(f, i)
        stats[f"{name}_{q}"] = {"value": f(range(nb), i), "ci95": [lo, hi]}
kept = {"frames": 0, "small": 0, "frames_lost": 0, "small_lost": 0, "foreign": 0, "finished": 0, "files": 0}
for f in glob.glob(f"{d}/*.stats.json"):
    s = json.load(open(f))
    kept["files"] += 1
    kept["finished"] += bool(s.get("finished"))
    kept["foreign"] += s.get("foreign", 0)
    for topic, n in s.get("written", {}).items():
        kept["frames" if "camera_frame" in topic else "small"] += n
    for topic, n in s.get("lost", {}).items():
        kept["frames_lost" if "camera_frame" in topic else "small_lost"] += n
rep = json.load(open(f"{d}/report.json"))
print(f"{cores} x {cpu}; period {rep['period_us']} µs; {len(states)} windows of {w} s, the first {skip} s of each left out")
for name, s in (("off", off), ("on", on)):
    print(f"  recorder {name:3}: {s['seconds']} s, per-second e2e p50 median {s['p50_us']} µs, p99 median {s['p99_us']} µs, {s['misses']} of {s['cycles']} cycles missed")
print(f"  {mode}, {nb} blocks:")
for name in ("ratio_of_medians", "median_of_block_ratios"):
    print(f"    on/off, {name.replace('_', ' ')}: " + ", ".join(
        f"{q} {stats[f'{name}_{q}']['value']:.3f} (95 % {stats[f'{name}_{q}']['ci95'][0]:.3f}-{stats[f'{name}_{q}']['ci95'][1]:.3f})" for q in ("p50", "p99")))
if nb <= 12:
    print("    per block (on/off p50, p99): " + ", ".join(f"{a:.3f} {b:.3f}" for a, b in blocks))
else:
    qs = lambda i: st.quantiles((b[i] for b in blocks), n=4)
    print("    per block, quartiles: p50 " + " / ".join(f"{x:.3f}" for x in qs(0)) + ", p99 " + " / ".join(f"{x:.3f}" for x in qs(1)))
print(f"  the whole run: {rep['deadline_misses']} of {rep['cycles']} missed, goals {rep['goals_reached']}/{rep['goals_attempted']}, collisions {rep['collisions']}")
print(f"  recorders: {kept['files']} ({kept['finished']} closed their file), {kept['small']} small messages and {kept['frames']} frames written, {kept['small_lost']} and {kept['frames_lost']} lost, {kept['foreign']} of another run")
print(json.dumps({"cpu_model": cpu, "cores": int(cores), "off": off, "on": on, "mode": mode, "window_s": w, "skip_s": skip, "stats": stats, "blocks": blocks, "recorders": kept}))
PY
pyrc=$?
[ "$keep" = 1 ] || rm -f "$out"/*.mcap
exit $pyrc
