#!/usr/bin/env bash
# `visuomotor train` of an earlier commit against the working tree's, as
# whole processes in turn. The host's speed drifts by up to 2x within
# minutes, so one run of each says little; here the two binaries run
# alternately (old first, then new first, and so on), each round on the
# same config and seed, and the script prints the CPU model, each side's
# median and range of the whole process's wall time and of the sampler
# thread's (`sampling_s`), the new/old ratio of each round (p10, p50,
# p90), and whether the two wrote the same map file byte for byte in every
# round (a change meant to be only faster must give the same bits).
#
#   tools/train_ab.sh --base 8ff6724
#   tools/train_ab.sh --base 8ff6724 --rounds 12 --config config/cells/five-joint.toml
#
# Options: --base COMMIT (required), --rounds N (8), --config FILE
# (config/default.toml), --seed S (1). The base commit is checked out in a
# scratch worktree under /tmp (removed afterwards) and built into
# target/train-ab (its first build compiles every dependency, about 8
# minutes on two cores; later ones only what changed). Release builds.
# Exits 2 on bad arguments or a failed build, 1 if a training run failed.
set -uo pipefail
export LC_ALL=C  # printf and awk read "1.234" whatever the user's locale

base=""
rounds=8
config="config/default.toml"
seed=1
die() { echo "train_ab: $*" >&2; exit 2; }
while [ $# -gt 0 ]; do
    case "$1" in
        --base) base="${2:-}"; shift 2 ;;
        --rounds) rounds="${2:-}"; shift 2 ;;
        --config) config="${2:-}"; shift 2 ;;
        --seed) seed="${2:-}"; shift 2 ;;
        -h|--help) sed -n '2,21p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) die "unknown argument '$1' (see --help)" ;;
    esac
done
[ -n "$base" ] || die "--base COMMIT is required"
[[ "$rounds" =~ ^[1-9][0-9]*$ ]] || die "--rounds must be a whole number of at least 1, got '$rounds'"
[[ "$seed" =~ ^[0-9]+$ ]] || die "--seed must be a whole number, got '$seed'"
root="$(git rev-parse --show-toplevel 2>/dev/null)" || die "run it inside the repository"
cd "$root" || exit 2
git rev-parse --verify -q "$base^{commit}" > /dev/null || die "no commit '$base'"
[ -f "$config" ] || die "--config $config: no such file"
config="$(realpath "$config")"
short="$(git rev-parse --short "$base")"

dir="$(mktemp -d /tmp/train_ab.XXXXXX)"
cleanup() {
    git -C "$root" worktree remove --force "$dir/base" > /dev/null 2>&1
    rm -rf "$dir"
}
trap cleanup EXIT
git worktree add -q --detach "$dir/base" "$base" || die "cannot check out $base"
echo "train_ab: building $short's visuomotor (target/train-ab) ..." >&2
( cd "$dir/base" && CARGO_TARGET_DIR="$root/target/train-ab" cargo build -q --release -p visuomotor ) \
    || die "$short's visuomotor did not build"
cp "$root/target/train-ab/release/visuomotor" "$dir/vm-old" || die "no binary from $short's build"
echo "train_ab: building the working tree's visuomotor ..." >&2
cargo build -q --release -p visuomotor || die "the working tree's visuomotor did not build"
cp "$root/target/release/visuomotor" "$dir/vm-new" || exit 2

# One run: prints "wall_s sampling_s" from its JSON line.
run() {
    local json
    json="$("$dir/vm-$1" train --config "$config" --seed "$seed" --out "$dir/$1.vmmap" --json 2> "$dir/$1.err")" \
        || { echo "train_ab: the $1 binary's training failed:" >&2; tail -3 "$dir/$1.err" >&2; exit 1; }
    local wall sampling
    wall="$(grep -o '"wall_s":[0-9.e+-]*' <<< "$json" | cut -d: -f2)"
    sampling="$(grep -o '"sampling_s":[0-9.e+-]*' <<< "$json" | cut -d: -f2)"
    [ -n "$wall" ] && [ -n "$sampling" ] || { echo "train_ab: no wall_s or sampling_s in the $1 binary's JSON" >&2; exit 1; }
    echo "$wall $sampling"
}

same=0
: > "$dir/rows"
for ((r = 0; r < rounds; r++)); do
    if ((r % 2 == 0)); then
        o="$(run old)" || exit 1
        n="$(run new)" || exit 1
    else
        n="$(run new)" || exit 1
        o="$(run old)" || exit 1
    fi
    echo "$o $n" >> "$dir/rows"
    cmp -s "$dir/old.vmmap" "$dir/new.vmmap" && same=$((same + 1))
    printf 'train_ab: round %d of %d: %s %.3f s, working tree %.3f s\n' "$((r + 1))" "$rounds" "$short" "${o%% *}" "${n%% *}" >&2
done

cpu="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')"
awk -v cpu="${cpu:-unknown CPU}" -v cores="$(nproc)" -v base="$short" -v same="$same" -v rounds="$rounds" \
    -v cfg="$(realpath --relative-to="$root" "$config")" -v seed="$seed" '
    function sort(a, n,   i, j, t) { for (i = 2; i <= n; i++) { t = a[i]; for (j = i - 1; j >= 1 && a[j] > t; j--) a[j + 1] = a[j]; a[j + 1] = t } }
    function q(a, n, f) { return a[int((n - 1) * f + 0.5) + 1] }
    { ow[NR] = $1; os[NR] = $2; nw[NR] = $3; ns[NR] = $4; ratio[NR] = $3 / $1 }
    END {
        n = NR
        sort(ow, n); sort(os, n); sort(nw, n); sort(ns, n); sort(ratio, n)
        printf "machine: %s, %d cores; %s, seed %s, %d rounds in turn\n", cpu, cores, cfg, seed, n
        printf "whole process: %s p50 %.3f s (%.3f-%.3f); working tree p50 %.3f s (%.3f-%.3f)\n", base, q(ow, n, 0.5), ow[1], ow[n], q(nw, n, 0.5), nw[1], nw[n]
        printf "sampler thread: %s p50 %.3f s; working tree p50 %.3f s\n", base, q(os, n, 0.5), q(ns, n, 0.5)
        printf "working tree / %s, round by round: p50 %.3f (p10 %.3f, p90 %.3f)\n", base, q(ratio, n, 0.5), q(ratio, n, 0.1), q(ratio, n, 0.9)
        printf "map files byte for byte the same in %d of %d rounds\n", same, rounds
    }' "$dir/rows"
