#!/usr/bin/env bash
# One map lookup (`Map::output` with the configured rule) of an earlier
# commit's vm-som against the working tree's, in one process. The host's
# speed drifts by up to 2x within minutes, more than a change to the lookup
# is worth, so two binaries run in turn cannot tell them apart; here both
# crates are linked into one scratch binary, which loads one map file into
# both, checks that they give the same joint angles bit for bit on every
# input, and then times batches of 100 lookups alternately, old then new,
# new then old. It prints the CPU model, each side's p50 (and p10-p90) per
# lookup, and the new/old ratio of neighbouring batches (p10, p50, p90).
#
#   tools/lookup_ab.sh --base 6e82d68
#   tools/lookup_ab.sh --base 6e82d68 --maps out/maps.vmmap --batches 8000
#
# Options: --base COMMIT (required), --maps FILE (out/maps.vmmap; trained
# with `visuomotor train` if missing), --config FILE (config/default.toml,
# for the output parameters), --batches N (4000), --cpu K (pin to CPU K,
# default 1; "off" not to pin). Map 1 of the file is timed on the inputs
# of its database. The base commit's vm-som must have the same public
# surface as the working tree's for this (`Map::from_parts`, `Neuron`,
# `RankPolicy`, `OutputParams`, `Ranking`); a build that fails exits 2,
# as do bad arguments. Release build, in a scratch directory under /tmp
# that is removed afterwards.
set -uo pipefail

base=""
maps="out/maps.vmmap"
config="config/default.toml"
batches=4000
cpu=1
die() { echo "lookup_ab: $*" >&2; exit 2; }
while [ $# -gt 0 ]; do
    case "$1" in
        --base) base="${2:-}"; shift 2 ;;
        --maps) maps="${2:-}"; shift 2 ;;
        --config) config="${2:-}"; shift 2 ;;
        --batches) batches="${2:-}"; shift 2 ;;
        --cpu) cpu="${2:-}"; shift 2 ;;
        -h|--help) sed -n '2,23p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) die "unknown argument '$1' (see --help)" ;;
    esac
done
[ -n "$base" ] || die "--base COMMIT is required"
[[ "$batches" =~ ^[1-9][0-9]*$ ]] || die "--batches must be a whole number of at least 1, got '$batches'"
[[ "$cpu" == off || "$cpu" =~ ^[0-9]+$ ]] || die "--cpu must be a CPU number or off, got '$cpu'"
root="$(git rev-parse --show-toplevel 2>/dev/null)" || die "run it inside the repository"
cd "$root" || exit 2
git rev-parse --verify -q "$base^{commit}" > /dev/null || die "no commit '$base'"
[ -f "$config" ] || die "--config $config: no such file"
config="$(realpath "$config")"
if [ ! -f "$maps" ]; then
    echo "lookup_ab: $maps missing, training it" >&2
    cargo run -q --release -p visuomotor -- train --config "$config" --out "$maps" > /dev/null \
        || die "training $maps failed"
fi
maps="$(realpath "$maps")"

dir="$(mktemp -d /tmp/lookup_ab.XXXXXX)"
trap 'rm -rf "$dir"' EXIT
git archive "$base" shared/vm-som | tar -x -C "$dir" || die "cannot read shared/vm-som at $base"
mv "$dir/shared/vm-som" "$dir/vm-som-old"
# The old crate outside the workspace: its dependencies spelled out.
cat > "$dir/vm-som-old/Cargo.toml" <<EOF
[package]
name = "vm-som-old"
version = "0.1.0"
edition = "2021"

[dependencies]
vm-cell = { path = "$root/shared/vm-cell" }
vm-config = { path = "$root/shared/vm-config" }
nalgebra = { version = "0.35", default-features = false, features = ["std"] }
rand = { version = "0.9", default-features = false, features = ["std"] }
thiserror = "2"
EOF
mkdir -p "$dir/ab/src"
cat > "$dir/ab/Cargo.toml" <<EOF
[package]
name = "ab"
version = "0.1.0"
edition = "2021"

[dependencies]
vm-som-old = { path = "../vm-som-old" }
vm-som = { path = "$root/shared/vm-som" }
vm-mapfile = { path = "$root/shared/vm-mapfile" }
vm-sim = { path = "$root/shared/vm-sim" }

[workspace]
EOF
cat > "$dir/ab/src/main.rs" <<'EOF'
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let arg = |i: usize| std::env::args().nth(i).expect("arguments");
    let (maps, config, base) = (arg(1), arg(2), arg(3));
    let batches: usize = arg(4).parse().expect("batches");
    let file = vm_mapfile::MapFile::load(std::path::Path::new(&maps)).expect("map file");
    let cfg = vm_sim::Config::load(std::path::Path::new(&config)).expect("config");
    let new = &file.maps[0];
    let rank = new.rank_policy();
    let neurons = new.neurons().iter().map(|n| vm_som_old::Neuron {
        w: n.w,
        jac: n.jac,
        theta: n.theta,
        xi_m: n.xi_m,
        xi_o: n.xi_o,
    });
    let old = vm_som_old::Map::from_parts(
        new.cameras(),
        new.n_joints(),
        vm_som_old::RankPolicy {
            max_rank: rank.max_rank,
            relative_tolerance: rank.relative_tolerance,
        },
        neurons.collect(),
    )
    .expect("the same neurons in the old crate");
    let p = cfg.som.output;
    let po = vm_som_old::OutputParams {
        lambda: p.lambda,
        weight_cutoff: p.weight_cutoff,
        robust: p.robust,
        rule: match p.rule {
            vm_som::OutputRule::Paper => vm_som_old::OutputRule::Paper,
            vm_som::OutputRule::Trapezoid => vm_som_old::OutputRule::Trapezoid,
        },
    };
    let inputs: Vec<_> = file.database.iter().filter_map(|t| new.input_from(&t.image)).collect();
    assert!(inputs.len() >= 100, "fewer than 100 inputs in the database");
    let mut rn = vm_som::Ranking::with_capacity(new.len());
    let mut ro = vm_som_old::Ranking::with_capacity(new.len());
    for u in &inputs {
        let a = new.output(u, &p, &mut rn).theta_rad.map(f64::to_bits);
        let b = old.output(u, &po, &mut ro).theta_rad.map(f64::to_bits);
        assert_eq!(a, b, "the two lookups differ at {u:?}");
    }
    let chunks: Vec<_> = inputs.chunks_exact(100).collect();
    let (mut to, mut tn, mut ratio) = (vec![], vec![], vec![]);
    for b in 0..batches {
        let chunk = chunks[(b / 2) % chunks.len()];
        let mut time_old = || {
            let t = Instant::now();
            for u in chunk {
                black_box(old.output(black_box(u), &po, &mut ro));
            }
            t.elapsed().as_secs_f64() * 1e6 / 100.0
        };
        let mut time_new = || {
            let t = Instant::now();
            for u in chunk {
                black_box(new.output(black_box(u), &p, &mut rn));
            }
            t.elapsed().as_secs_f64() * 1e6 / 100.0
        };
        let (a, n) = if b % 2 == 0 {
            let a = time_old();
            (a, time_new())
        } else {
            let n = time_new();
            (time_old(), n)
        };
        to.push(a);
        tn.push(n);
        ratio.push(n / a);
    }
    for v in [&mut to, &mut tn, &mut ratio] {
        v.sort_by(f64::total_cmp);
    }
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| "unknown CPU".into());
    println!("machine: {cpu}; map 1 of {maps}, {} neurons, {} inputs", new.len(), inputs.len());
    println!("lookup p50 per call: {base} {:.3} us (p10 {:.3}, p90 {:.3}); working tree {:.3} us (p10 {:.3}, p90 {:.3})",
        q(&to, 0.5), q(&to, 0.1), q(&to, 0.9), q(&tn, 0.5), q(&tn, 0.1), q(&tn, 0.9));
    println!("working tree / {base}, neighbouring batches of 100: p50 {:.3} (p10 {:.3}, p90 {:.3}) over {batches} batches; answers bit for bit the same",
        q(&ratio, 0.5), q(&ratio, 0.1), q(&ratio, 0.9));
}
EOF
echo "lookup_ab: building $base's vm-som beside the working tree's ..." >&2
( cd "$dir/ab" && CARGO_TARGET_DIR="$dir/target" cargo build -q --release ) \
    || die "the scratch binary did not build (does $base's vm-som have the same public surface?)"
run=("$dir/target/release/ab" "$maps" "$config" "$(git rev-parse --short "$base")" "$batches")
if [ "$cpu" != off ]; then
    taskset -c "$cpu" "${run[@]}"
else
    "${run[@]}"
fi
