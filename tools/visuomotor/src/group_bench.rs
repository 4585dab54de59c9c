//! `visuomotor bench-group`: the process group's latency at 1 kHz against
//! the bare hop chain measured in the same run, and the fastest cycle the
//! group sustains. It runs the `supervisor` binary (next to this one) and
//! reads its JSON reports.
//!
//! A shared host's speed drifts by 2-3x within minutes, so one group leg
//! then one bare leg can compare two different machines. The main
//! comparison is therefore several pairs of shorter legs, the order
//! alternating (group then bare, bare then group, ...), and its ratios are
//! the median of the pairs'.

use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// One supervisor run's figures.
#[derive(Clone, Debug, Serialize)]
pub struct Leg {
    /// The bare hop chain (no work) or the full group.
    pub bare: bool,
    /// Scenario run.
    pub scenario: String,
    /// Cycle period, µs.
    pub period_us: u64,
    /// Cycles measured.
    pub cycles: u64,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Share of cycles missed.
    pub deadline_miss_rate: f64,
    /// End-to-end latency percentiles, µs.
    pub e2e_latency_us: Value,
    /// Per hop.
    pub hops: Value,
    /// Per stage's work.
    pub execution_us: Value,
    /// Collisions during the run.
    pub collisions: u64,
    /// The CPU the members' cycles shared, if any.
    pub cycle_cpu: Option<u64>,
    /// Whether idle CPUs polled.
    pub idle_poll: bool,
    /// Whether the cameras rendered ahead.
    pub render_ahead: bool,
    /// Frames rendered ahead and at their tick.
    pub frames: Value,
    /// How late the servo woke for its ticks, µs percentiles.
    pub tick_late_us: Value,
    /// Runs of consecutive misses, and the longest.
    pub miss_runs: u64,
    /// The longest run of consecutive misses.
    pub longest_miss_run: u64,
}

/// One group leg and the bare leg run next to it.
#[derive(Clone, Debug, Serialize)]
pub struct Pair {
    /// The full group at the configured period.
    pub group: Leg,
    /// The bare chain at the same period.
    pub bare: Leg,
    /// Whether the bare leg ran first.
    pub bare_first: bool,
    /// group p50 / bare p50 of the end-to-end latency.
    pub p50_ratio: f64,
    /// group p99 / bare p99.
    pub p99_ratio: f64,
}

/// The benchmark's result.
#[derive(Clone, Debug, Serialize)]
pub struct GroupBench {
    /// CPU model and cores of the machine that ran it.
    pub machine: String,
    /// The machine and its floors for one frame, measured before the legs.
    pub floors: crate::bench::MachineInfo,
    /// The pairs of legs, in the order run.
    pub pairs: Vec<Pair>,
    /// Index in `pairs` of the pair whose p50 ratio is `p50_ratio`.
    pub median_pair: usize,
    /// The median over the pairs of group p50 / bare p50 of the end-to-end
    /// latency (of an even count, the upper of the middle two).
    pub p50_ratio: f64,
    /// The median over the pairs of group p99 / bare p99.
    pub p99_ratio: f64,
    /// Deadline misses and cycles of all the group legs together.
    pub group_deadline_misses: u64,
    /// Cycles of all the group legs.
    pub group_cycles: u64,
    /// Deadline misses of all the bare legs together.
    pub bare_deadline_misses: u64,
    /// Cycles of all the bare legs.
    pub bare_cycles: u64,
    /// The rate sweep: each period tried, shortest last.
    pub sweep: Vec<Leg>,
    /// The shortest period with at most 0.1 % deadline misses, µs.
    pub fastest_sustained_period_us: Option<u64>,
}

/// How the group uses the machine (each `None`: the config's).
#[derive(Clone, Debug, Default)]
pub struct HostOptions {
    /// `--cycle-cpu`: auto, off or a CPU number.
    pub cycle_cpu: Option<String>,
    /// `--idle-poll`.
    pub idle_poll: Option<bool>,
    /// `--render-ahead`.
    pub render_ahead: Option<bool>,
}

/// The `supervisor` binary next to this one (an error saying to build it
/// if it is missing).
pub fn supervisor_bin() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let p = exe.with_file_name("supervisor");
    anyhow::ensure!(
        p.exists(),
        "{} is missing: build the workspace (cargo build --release)",
        p.display()
    );
    Ok(p)
}

/// Runs the supervisor once and returns its report.
fn run_once(
    config: &Path,
    maps: &Path,
    host: &HostOptions,
    bare: bool,
    scenario: &str,
    period_us: u64,
    duration_s: f64,
) -> anyhow::Result<Leg> {
    let report = std::env::temp_dir().join(format!(
        "vm-bench-group-{}-{}-{period_us}.json",
        std::process::id(),
        if bare { "bare" } else { "group" }
    ));
    let prefix = format!("vmbench{}_", std::process::id());
    let mut cmd = Command::new(supervisor_bin()?);
    cmd.arg("run")
        .args(["--config", &config.display().to_string()])
        .args(["--maps", &maps.display().to_string()])
        .args(["--scenario", scenario])
        .args(["--duration-s", &duration_s.to_string()])
        .args(["--period-us", &period_us.to_string()])
        .args(["--report", &report.display().to_string()])
        .args(["--ipc-prefix", &prefix, "--quiet", "--no-figures"]);
    if bare {
        cmd.arg("--bare");
    }
    if let Some(c) = &host.cycle_cpu {
        cmd.args(["--cycle-cpu", c]);
    }
    if let Some(p) = host.idle_poll {
        cmd.args(["--idle-poll", &p.to_string()]);
    }
    if let Some(r) = host.render_ahead {
        cmd.args(["--render-ahead", &r.to_string()]);
    }
    let status = cmd.status()?;
    anyhow::ensure!(status.success(), "supervisor run failed: {status}");
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&report)?)?;
    let _ = std::fs::remove_file(&report);
    Ok(Leg {
        bare,
        scenario: scenario.to_string(),
        period_us,
        cycles: r["cycles"].as_u64().unwrap_or(0),
        deadline_misses: r["deadline_misses"].as_u64().unwrap_or(0),
        deadline_miss_rate: r["deadline_miss_rate"].as_f64().unwrap_or(f64::NAN),
        e2e_latency_us: r["e2e_latency_us"].clone(),
        hops: r["hops"].clone(),
        execution_us: r["execution_us"].clone(),
        collisions: r["collisions"].as_u64().unwrap_or(0),
        cycle_cpu: r["cycle_cpu"].as_u64(),
        idle_poll: r["idle_poll"].as_bool().unwrap_or(false),
        render_ahead: r["render_ahead"].as_bool().unwrap_or(false),
        frames: r["frames"].clone(),
        tick_late_us: r["tick_late_us"].clone(),
        miss_runs: r["miss_runs"].as_u64().unwrap_or(0),
        longest_miss_run: r["longest_miss_run"].as_u64().unwrap_or(0),
    })
}

fn pct(l: &Leg, k: &str) -> f64 {
    l.e2e_latency_us[k].as_f64().unwrap_or(f64::NAN)
}

/// The median of `v` (of an even count, the upper of the middle two, so
/// that it is one of the values).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    vm_bench::quantile(&v, 0.5)
}

/// Runs the benchmark: the full group (the `random` scenario: the arm keeps
/// moving, three frames rendered every cycle) and the bare chain for
/// `duration_s` each at `period_us`, in `pairs` pairs of legs of
/// `duration_s / pairs`, then the sweep over `sweep_us` periods for
/// `sweep_s` each, with the host settings of `host`.
#[allow(clippy::too_many_arguments)]
pub fn run(
    config: &Path,
    maps: &Path,
    host: &HostOptions,
    period_us: u64,
    duration_s: f64,
    pairs: usize,
    sweep_us: &[u64],
    sweep_s: f64,
) -> anyhow::Result<GroupBench> {
    anyhow::ensure!(pairs > 0, "at least one pair of legs");
    let floors = crate::bench::MachineInfo::measure();
    let leg_s = duration_s / pairs as f64;
    let mut done = Vec::new();
    for i in 0..pairs {
        let bare_first = i % 2 == 1;
        let mut legs = [None, None];
        for bare in [bare_first, !bare_first] {
            vm_node::errln!(
                "pair {} of {pairs}: {} at {period_us} µs for {leg_s} s ...",
                i + 1,
                if bare { "bare hop chain" } else { "full group" }
            );
            let (scenario, slot) = if bare { ("idle", 1) } else { ("random", 0) };
            legs[slot] = Some(run_once(
                config, maps, host, bare, scenario, period_us, leg_s,
            )?);
        }
        let [Some(group), Some(bare)] = legs else {
            unreachable!("both legs ran")
        };
        done.push(Pair {
            p50_ratio: pct(&group, "p50") / pct(&bare, "p50"),
            p99_ratio: pct(&group, "p99") / pct(&bare, "p99"),
            group,
            bare,
            bare_first,
        });
    }
    let p50_ratio = median(done.iter().map(|p| p.p50_ratio).collect());
    let p99_ratio = median(done.iter().map(|p| p.p99_ratio).collect());
    let median_pair = done
        .iter()
        .position(|p| p.p50_ratio.total_cmp(&p50_ratio).is_eq())
        .unwrap_or(0);
    let sum = |f: fn(&Pair) -> u64| done.iter().map(f).sum::<u64>();
    let mut sweep = Vec::new();
    let mut fastest = None;
    for &p in sweep_us {
        vm_node::errln!("full group at {p} µs for {sweep_s} s ...");
        let leg = run_once(config, maps, host, false, "random", p, sweep_s)?;
        if leg.deadline_miss_rate <= 1e-3 {
            fastest = Some(fastest.map_or(p, |f: u64| f.min(p)));
        }
        sweep.push(leg);
    }
    Ok(GroupBench {
        machine: crate::cells::machine(),
        floors,
        group_deadline_misses: sum(|p| p.group.deadline_misses),
        group_cycles: sum(|p| p.group.cycles),
        bare_deadline_misses: sum(|p| p.bare.deadline_misses),
        bare_cycles: sum(|p| p.bare.cycles),
        pairs: done,
        p50_ratio,
        p99_ratio,
        median_pair,
        sweep,
        fastest_sustained_period_us: fastest,
    })
}

impl GroupBench {
    /// The pair whose p50 ratio is the median.
    pub fn median(&self) -> &Pair {
        &self.pairs[self.median_pair]
    }
}

/// A side-by-side table of the two legs (of the median pair).
pub fn table(b: &GroupBench) -> String {
    let Pair { group, bare, .. } = b.median();
    let on = |l: &Leg| {
        l.cycle_cpu
            .map_or("any CPU".to_string(), |c| format!("CPU {c}"))
    };
    let mut s = format!(
        "{}; cycles on {} (group), {} (bare)\n",
        b.machine,
        on(group),
        on(bare)
    );
    s += &b.floors.line();
    s.push('\n');
    let list = |f: fn(&Pair) -> f64| {
        b.pairs
            .iter()
            .map(|p| format!("{:.2}", f(p)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    s += &format!(
        "group / bare, {} pairs of legs: e2e p50 {} (median {:.2}); p99 {} (median {:.2})\n",
        b.pairs.len(),
        list(|p| p.p50_ratio),
        b.p50_ratio,
        list(|p| p.p99_ratio),
        b.p99_ratio
    );
    if b.pairs.len() > 1 {
        s += "the pair with the median p50 ratio:\n";
    }
    s += &format!(
        "{:<24}{:>12}{:>12}{:>8}\n",
        "end-to-end, µs", "group", "bare chain", "ratio"
    );
    for k in ["p50", "p90", "p99", "p999", "max"] {
        let (g, r) = (pct(group, k), pct(bare, k));
        s += &format!("{k:<24}{g:>12.1}{r:>12.1}{:>8.2}\n", g / r);
    }
    for hop in [
        "servo_to_camera",
        "camera_to_tracker",
        "tracker_to_controller",
        "controller_to_servo",
    ] {
        let g = group.hops[hop]["p50"].as_f64().unwrap_or(f64::NAN);
        let r = bare.hops[hop]["p50"].as_f64().unwrap_or(f64::NAN);
        s += &format!(
            "{:<24}{g:>12.1}{r:>12.1}{:>8.2}\n",
            format!("{hop} p50"),
            g / r
        );
    }
    for k in ["p50", "p99", "max"] {
        let g = group.tick_late_us[k].as_f64().unwrap_or(f64::NAN);
        let r = bare.tick_late_us[k].as_f64().unwrap_or(f64::NAN);
        s += &format!("{:<24}{g:>12.1}{r:>12.1}\n", format!("servo woke late {k}"));
    }
    s += &format!(
        "{:<24}{:>12}{:>12}\n",
        "runs of misses",
        format!("{} (max {})", group.miss_runs, group.longest_miss_run),
        format!("{} (max {})", bare.miss_runs, bare.longest_miss_run)
    );
    s += &format!(
        "{:<24}{:>12}{:>12}\n",
        "deadline misses",
        format!("{}/{}", group.deadline_misses, group.cycles),
        format!("{}/{}", bare.deadline_misses, bare.cycles)
    );
    if b.pairs.len() > 1 {
        let rate = |m: u64, c: u64| 100.0 * m as f64 / c.max(1) as f64;
        s += &format!(
            "deadline misses, all legs: group {}/{} ({:.3} %), bare chain {}/{} ({:.3} %)\n",
            b.group_deadline_misses,
            b.group_cycles,
            rate(b.group_deadline_misses, b.group_cycles),
            b.bare_deadline_misses,
            b.bare_cycles,
            rate(b.bare_deadline_misses, b.bare_cycles)
        );
    }
    let ex = |l: &Leg, k: &str| l.execution_us[k]["p50"].as_f64().unwrap_or(f64::NAN);
    s += &format!(
        "{:<24}{:>12.1}{:>12.1}\n",
        "camera work p50",
        ex(group, "camera"),
        ex(bare, "camera")
    );
    s += &format!(
        "frames (group)          {} rendered ahead (p50 {:.1} µs), {} at their tick{}\n",
        group.frames["ahead"].as_u64().unwrap_or(0),
        ex(group, "camera_ahead"),
        group.frames["at_tick"].as_u64().unwrap_or(0),
        if group.render_ahead {
            ""
        } else {
            " (render_ahead off)"
        }
    );
    for l in &b.sweep {
        s += &format!(
            "sweep {:>5} µs: {} cycles, {} misses ({:.3} %), e2e p50 {:.0} µs p99 {:.0} µs\n",
            l.period_us,
            l.cycles,
            l.deadline_misses,
            100.0 * l.deadline_miss_rate,
            pct(l, "p50"),
            pct(l, "p99")
        );
    }
    s += &format!(
        "fastest period with <= 0.1 % misses: {}\n",
        b.fastest_sustained_period_us
            .map_or("none of those tried".to_string(), |p| format!("{p} µs"))
    );
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_median_of_the_pairs_is_one_of_their_ratios() {
        assert_eq!(super::median(vec![1.4, 0.6, 1.1]), 1.1);
        assert_eq!(super::median(vec![1.2, 0.9]), 1.2);
        assert_eq!(super::median(vec![0.8]), 0.8);
    }
}
