#!/usr/bin/env bash
# The group on two hosts against one, in one run: a bare Zenoh ping-pong
# (the bridge bench, 5,000 round trips of an observation's size), the
# one-host group, the split group (`supervisor run --split`) and the
# ping-pong again, each `random` with the same seed, and what the split adds
# to the e2e p50 as a multiple of the bare round trip (the mean of the two
# ping-pongs). Release builds; prints the CPU model.
#
#   tools/split_bench.sh                 one set, 60 s a group
#   tools/split_bench.sh -n 3 -d 20      three sets of 20 s
#   tools/split_bench.sh --period-us 700 at another rate
#
# Each set prints four lines; the reports stay in the output directory
# (default: a new one under /tmp). Exits 2 on bad arguments or a failed build.
set -uo pipefail

sets=1
duration=60
period=""
seed=5
out=""

usage() {
    sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'
}

while [ $# -gt 0 ]; do
    case "$1" in
        -n) sets="${2:-}"; shift 2 ;;
        -d) duration="${2:-}"; shift 2 ;;
        --period-us) period="${2:-}"; shift 2 ;;
        --seed) seed="${2:-}"; shift 2 ;;
        --out) out="${2:-}"; shift 2 ;;
        -h|--help) usage; exit 0 ;;
        *) echo "split_bench.sh: unknown argument ${1}" >&2; usage >&2; exit 2 ;;
    esac
done
for v in "$sets" "$duration" "$seed"; do
    [[ "$v" =~ ^[0-9]+$ && "$v" -gt 0 ]] || { echo "split_bench.sh: ${v}: a positive whole number is needed" >&2; exit 2; }
done
[ -z "$period" ] || [[ "$period" =~ ^[0-9]+$ ]] || { echo "split_bench.sh: --period-us ${period}: whole µs" >&2; exit 2; }

cd "$(dirname "$0")/.." || exit 2
cargo build --release -q --workspace --bins && cargo build --release -q -p zenoh_bridge --examples || exit 2
[ -n "$out" ] || out=$(mktemp -d /tmp/vm-split-bench.XXXXXX)
mkdir -p "$out"
maps=out/maps.vmmap
extra=(--scenario random --seed "$seed" --duration-s "$duration" --maps "$maps" --no-figures --quiet)
[ -z "$period" ] || extra+=(--period-us "$period")

for i in $(seq 1 "$sets"); do
    ./target/release/examples/bridge_bench 5000 unix > "$out/$i-bare1.txt" 2>&1 || exit 1
    ./target/release/supervisor run "${extra[@]}" --report "$out/$i-one.json" --ipc-prefix "vmsb1_$$_$i" > "$out/$i-one.log" 2>&1
    ./target/release/supervisor run --split "${extra[@]}" --report "$out/$i-split.json" --ipc-prefix "vmsb2_$$_$i" > "$out/$i-split.log" 2>&1
    ./target/release/examples/bridge_bench 5000 unix > "$out/$i-bare2.txt" 2>&1 || exit 1
    python3 - "$out" "$i" <<'PY'
import json, sys
d, i = sys.argv[1], sys.argv[2]
def bench(f):
    return json.loads(open(f).read().strip().splitlines()[-1])
b1, b2 = bench(f"{d}/{i}-bare1.txt"), bench(f"{d}/{i}-bare2.txt")
one, sp = (json.load(open(f"{d}/{i}-{k}.json")) for k in ("one", "split"))
rtt = (b1["bare"]["p50_us"] + b2["bare"]["p50_us"]) / 2
bridged = (b1["bridged"]["p50_us"] + b2["bridged"]["p50_us"]) / 2
m = b1["machine"]
print(f"set {i}: {m['cpu_model']}, {m['cores']} cores; {one['period_us']} µs period; bare Zenoh round trip p50 {b1['bare']['p50_us']:.0f} / {b2['bare']['p50_us']:.0f} µs, through two bridges {bridged:.0f} µs")
for name, r in (("one host", one), ("split", sp)):
    e = r["e2e_latency_us"]
    print(f"  {name:8}: e2e p50 {e['p50']:.0f} p99 {e['p99']:.0f} µs, misses {r['deadline_misses']} of {r['cycles']} ({100 * r['deadline_miss_rate']:.3f} %), goals {r['goals_reached']}/{r['goals_attempted']}, collisions {r['collisions']}, late commands acted on {r['late_commands']}")
extra = sp["e2e_latency_us"]["p50"] - one["e2e_latency_us"]["p50"]
print(f"  the split adds {extra:.0f} µs to the e2e p50: {extra / rtt:.2f} bare round trips")
PY
done
echo "reports: $out"
