//! The JSON report of a run, built once at its end from the metrics, the
//! goal driver, the faults and the process table.

use crate::faults::FaultReport;
use crate::goals::{GoalDriver, GoalOutcome};
use crate::group::Event;
use crate::metrics::{DroppedReport, Metrics, Percentiles};
use serde::Serialize;
use std::collections::BTreeMap;

/// The JSON report of a run.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// Scenario.
    pub scenario: String,
    /// The bare hop chain (no work in any stage).
    pub bare: bool,
    /// Cycles since the loop closed.
    pub cycles: u64,
    /// The cycle period, µs.
    pub period_us: u64,
    /// Cycles whose command came after the next tick.
    pub deadline_misses: u64,
    /// `deadline_misses / cycles`.
    pub deadline_miss_rate: f64,
    /// Runs of consecutive missed cycles: one long run is a stall (the
    /// machine held the group up), many short ones a chain near its period.
    pub miss_runs: u64,
    /// The longest run of consecutive missed cycles.
    pub longest_miss_run: u64,
    /// JointState stamp → matching JointCommand's arrival at the servo.
    pub e2e_latency_us: Percentiles,
    /// How late the servo woke for each tick, µs: the machine's timer and
    /// scheduler, before any hop; the chain has the period minus this.
    pub tick_late_us: Percentiles,
    /// Per hop (the latest camera for the camera hops).
    pub hops: BTreeMap<String, Percentiles>,
    /// Per stage's work on the cycle (each camera's counted under
    /// `camera`, from the tick's state to its frame's send), and
    /// `camera_ahead`: the frames' rendering done ahead of their tick.
    pub execution_us: BTreeMap<String, Percentiles>,
    /// Whether the cameras rendered ahead (`group.render_ahead`).
    pub render_ahead: bool,
    /// The frames the tracker had in time: rendered ahead and sent at the
    /// tick, or rendered at the tick (the state had changed, or not ahead).
    pub frames: FramesRendered,
    /// Restarts per process.
    pub restarts: BTreeMap<String, u32>,
    /// Exits, hangs and restarts, in order.
    pub events: Vec<Event>,
    /// Ticks with a link in an obstacle.
    pub collisions: u64,
    /// Smallest link clearance, m.
    pub min_clearance_m: f64,
    /// The (last) goal was reached.
    pub goal_reached: bool,
    /// Goals reached (the random scenario counts them).
    pub goals_reached: u32,
    /// Ground-truth image error at the end, in the last map's cameras, px.
    pub final_error_px: f64,
    /// Map changeovers while following a route.
    pub changeovers: u32,
    /// Largest joint jump at a changeover, degrees.
    pub max_joint_jump_deg_at_changeover: f64,
    /// Tracker centroid error against ground truth, whole markers, px.
    pub tracker_error_px: TrackerError,
    /// Camera-cycles marked stale, cameras 1–3.
    pub stale_frames: [u64; 3],
    /// Commanded cycles in which camera 3 (read by both maps) was stale,
    /// the cycle before commanded too.
    pub top_stale_cycles: u64,
    /// Of those, the cycles whose command moved (motion from stale data;
    /// checked here against the servo's received commands, not taken from
    /// the controller), and the largest move, degrees.
    pub moved_on_stale_top: u64,
    /// See `moved_on_stale_top`.
    pub max_motion_on_stale_top_deg: f64,
    /// Commands the servo refused.
    pub rejected_commands: u64,
    /// Missed cycles in which the servo acted on a command that came late
    /// (on two hosts, within `[hosts] command_max_age_us`).
    pub late_commands: u64,
    /// The oldest such command, ticks (never more than the age allows).
    pub late_command_age_max_ticks: u32,
    /// Commands the controller computed from the joint state of a tick
    /// other than the one its observation's frames show: it keeps the last
    /// few states to pair them, so only where that tick's state never came.
    pub states_of_other_ticks: u64,
    /// Wall time of the run (after start-up), s.
    pub wall_s: f64,
    /// Why the run ended (`failed` when the group was stopped by a
    /// failure; then `failure` says which).
    pub ended: String,
    /// The failure that stopped the group (a member past its restart
    /// intensity, a member that never became ready), if any.
    pub failure: Option<String>,
    /// `SCHED_FIFO` priority the members ran at (0: normal scheduling).
    pub realtime_priority: u32,
    /// The CPU the members' cycle threads shared (`group.cycle_cpu`), if
    /// any.
    pub cycle_cpu: Option<usize>,
    /// How many of the six members ran their cycle on it (from their
    /// affinity once all were ready).
    pub members_on_cycle_cpu: usize,
    /// Whether idle CPUs polled instead of sleeping during the run
    /// (`group.idle_poll`, where allowed).
    pub idle_poll: bool,
    /// Dead iceoryx2 nodes whose resources were removed (a killed earlier
    /// run's, a killed member's).
    pub dead_nodes_cleaned: usize,
    /// The injected faults and how the group coped.
    pub faults: Vec<FaultReport>,
    /// Handovers to the other map after the active one lost sight.
    pub map_switches: u64,
    /// The `learn` scenario: the learned maps evaluated on test targets
    /// (ground truth), as `visuomotor eval` reports it.
    pub learned: Option<serde_json::Value>,
    /// The `learn` scenario: servo ticks with a link in an obstacle while
    /// learning, per 1,000 targets learned (beside the accuracy: on a real
    /// cell each is a touch of the arm).
    pub learn_collisions_per_1000_targets: Option<f64>,
    /// The run id every member's messages carried (hex).
    pub run_id: String,
    /// Messages each member (and the supervisor itself) dropped: of another
    /// run, from an unexpected sender, or malformed. Summed over restarts.
    pub dropped_messages: BTreeMap<String, DroppedReport>,
    /// The heartbeat deadline the members were watched with, ms.
    pub heartbeat_deadline_ms: f64,
    /// Per member, the longest gap between two of its heartbeats while it
    /// ran (over its instances), ms: how close it came to a hang verdict.
    pub heartbeat_gap_ms: BTreeMap<String, f64>,
    /// The maps that commanded the servo, in order (1 or 2; a change is a
    /// changeover or a handover), at most 64.
    pub maps_used: Vec<u32>,
    /// Goals done (reached, unreachable or timed out; not the one the run
    /// ended on).
    pub goals_attempted: usize,
    /// Of those, reported unreachable, with the controller's reason.
    pub goals_unreachable: usize,
    /// Of those, not reached within the goal timeout.
    pub goals_timed_out: usize,
    /// Goals done that a map can see whole with the arm out of the way
    /// (ground truth; the others an obstacle hides from every map).
    pub goals_a_map_sees: usize,
    /// Of those, reached.
    pub goals_a_map_sees_reached: usize,
    /// Holds of over 1 s for which the controller gave no reason (a
    /// defect: every hold has one).
    pub unexplained_holds: u32,
    /// Every goal shown and what became of it.
    pub goals: Vec<crate::goals::GoalRecord>,
    /// Seconds whose status line was past a warn threshold
    /// (`group.warn_miss_ratio`, `group.warn_p99_ratio`).
    pub seconds_past_warn: u64,
    /// The error thresholds the run broke (`supervisor run --check` fails
    /// when there is one): `group.error_miss_ratio`, `group.error_p99_ratio`.
    pub check_failed: Vec<String>,
    /// The recording (`--record`): the file, what the recorder kept and
    /// lost, and whether it died.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<crate::record::RecordingReport>,
    /// Why the run did not do what its scenario asks (a named scenario's
    /// goal not reached, a goal of `random` timed out, `learn` not
    /// finished); the exit code is then 1.
    pub missed: Option<String>,
    /// Why the figures (`--figures`) could not be written, if they could
    /// not: the report is written all the same, then the exit code is 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub figures_error: Option<String>,
    /// On two hosts: the host this report is from (the cell leads and
    /// merges the control host's in).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub host: Option<crate::hosts::Host>,
    /// The members this supervisor ran.
    pub members: Vec<String>,
    /// On two hosts: the bridges' endpoint (under `--split` TCP over a
    /// veth pair into the control host's network namespace, or a Unix
    /// socket where none could be made).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link_endpoint: Option<String>,
    /// On two hosts: the bridge's counts (its stats file at the end).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bridge: Option<serde_json::Value>,
    /// What the link's faults did.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub link_faults: Vec<crate::hosts::LinkFaultReport>,
    /// `--split`: the control host's members, restarts, events, drops and
    /// bridge counts, from its own supervisor's report.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub control_host: Option<serde_json::Value>,
}

/// Tracker accuracy.
#[derive(Clone, Debug, Serialize, Default)]
pub struct TrackerError {
    /// Samples (markers × cameras × cycles).
    pub count: u64,
    /// Mean, px.
    pub mean: f64,
    /// Median, px.
    pub p50: f64,
    /// 99th percentile, px.
    pub p99: f64,
    /// Largest, px.
    pub max: f64,
    /// Markers flagged partial.
    pub partial: u64,
}

/// What the report holds besides the metrics and the goal driver's counts.
pub struct Outcome {
    /// Scenario name.
    pub scenario: String,
    /// The bare hop chain.
    pub bare: bool,
    /// The cycle period, µs.
    pub period_us: u64,
    /// Restarts per member.
    pub restarts: BTreeMap<String, u32>,
    /// What happened to the members.
    pub events: Vec<Event>,
    /// Ground-truth image error at the end, px.
    pub final_error_px: f64,
    /// Wall time after start-up, s.
    pub wall_s: f64,
    /// Why the run ended.
    pub ended: String,
    /// The failure that stopped it, if any.
    pub failure: Option<String>,
    /// `SCHED_FIFO` priority of the members (0: normal).
    pub realtime_priority: u32,
    /// The members' cycle CPU, if any.
    pub cycle_cpu: Option<usize>,
    /// Members found on it once all were ready.
    pub members_on_cycle_cpu: usize,
    /// Whether idle CPUs polled.
    pub idle_poll: bool,
    /// Whether the cameras rendered ahead.
    pub render_ahead: bool,
    /// Dead nodes whose resources were removed.
    pub dead_nodes_cleaned: usize,
    /// The injected faults.
    pub faults: Vec<FaultReport>,
    /// The run id (hex).
    pub run_id: String,
    /// Dropped messages per member.
    pub dropped_messages: BTreeMap<String, DroppedReport>,
    /// The heartbeat deadline, ms.
    pub heartbeat_deadline_ms: f64,
    /// Longest heartbeat gap per member, ms.
    pub heartbeat_gap_ms: BTreeMap<String, f64>,
}

/// How the frames the tracker had in time were rendered.
#[derive(Serialize, Debug, Clone, Copy, Default)]
pub struct FramesRendered {
    /// Rendered ahead, sent at the tick.
    pub ahead: u64,
    /// Rendered at the tick.
    pub at_tick: u64,
}

/// The report of a run.
pub fn build(o: Outcome, m: &Metrics, goals: &GoalDriver) -> RunReport {
    let hops = [
        ("servo_to_camera", &m.servo_to_camera),
        ("camera_to_tracker", &m.camera_to_tracker),
        ("tracker_to_controller", &m.tracker_to_controller),
        ("controller_to_servo", &m.controller_to_servo),
    ];
    let execution = [
        ("servo", &m.exec_servo),
        ("camera", &m.exec_camera),
        ("tracker", &m.exec_tracker),
        ("controller", &m.exec_controller),
        ("camera_ahead", &m.exec_camera_ahead),
    ];
    let table = |rows: &[(&str, &crate::metrics::Latency)]| {
        rows.iter()
            .map(|(k, v)| (k.to_string(), v.percentiles()))
            .collect::<BTreeMap<_, _>>()
    };
    let tp = m.tracker_error.percentiles();
    let count = |o| goals.records.iter().filter(|r| r.outcome == o).count();
    let seen = goals.seen_by_a_map();
    RunReport {
        scenario: o.scenario,
        bare: o.bare,
        cycles: m.cycles,
        period_us: o.period_us,
        deadline_misses: m.deadline_misses,
        deadline_miss_rate: m.deadline_misses as f64 / m.cycles.max(1) as f64,
        miss_runs: m.miss_runs,
        longest_miss_run: m.longest_miss_run,
        e2e_latency_us: m.e2e.percentiles(),
        tick_late_us: m.tick_late.percentiles(),
        hops: table(&hops),
        execution_us: table(&execution),
        render_ahead: o.render_ahead,
        frames: FramesRendered {
            ahead: m.frames_ahead,
            at_tick: m.frames_at_tick,
        },
        restarts: o.restarts,
        events: o.events,
        collisions: m.collisions,
        min_clearance_m: m.min_clearance_m,
        goal_reached: goals.goal_reached,
        goals_reached: goals.reached,
        final_error_px: o.final_error_px,
        changeovers: goals.changeovers.0,
        max_joint_jump_deg_at_changeover: goals.changeovers.1.to_degrees(),
        tracker_error_px: TrackerError {
            count: m.tracker_error_count,
            mean: m.tracker_error_sum / m.tracker_error_count.max(1) as f64,
            // The histogram holds 1/1000 px (+1), read back as "µs".
            p50: tp.p50,
            p99: tp.p99,
            max: m.tracker_error_max,
            partial: m.tracker_partial,
        },
        stale_frames: m.stale,
        top_stale_cycles: m.top_stale_cycles,
        moved_on_stale_top: m.moved_on_stale_top,
        max_motion_on_stale_top_deg: m.max_motion_on_stale_top_rad.to_degrees(),
        rejected_commands: m.rejected_commands,
        late_commands: m.late_commands,
        late_command_age_max_ticks: m.late_command_age_max,
        states_of_other_ticks: m.states_of_other_ticks,
        wall_s: o.wall_s,
        ended: o.ended,
        failure: o.failure,
        realtime_priority: o.realtime_priority,
        cycle_cpu: o.cycle_cpu,
        members_on_cycle_cpu: o.members_on_cycle_cpu,
        idle_poll: o.idle_poll,
        dead_nodes_cleaned: o.dead_nodes_cleaned,
        faults: o.faults,
        map_switches: goals.map_switches,
        learned: None,
        learn_collisions_per_1000_targets: None,
        run_id: o.run_id,
        dropped_messages: o.dropped_messages,
        heartbeat_deadline_ms: o.heartbeat_deadline_ms,
        heartbeat_gap_ms: o.heartbeat_gap_ms,
        maps_used: m.maps_used.clone(),
        goals_attempted: goals.attempted(),
        goals_unreachable: count(GoalOutcome::Unreachable),
        goals_timed_out: count(GoalOutcome::TimedOut),
        goals_a_map_sees: seen.0,
        goals_a_map_sees_reached: seen.1,
        unexplained_holds: goals.unexplained_holds,
        goals: goals.records.clone(),
        recording: None,
        seconds_past_warn: 0,
        check_failed: Vec::new(),
        figures_error: None,
        missed: None,
        host: None,
        members: vec![],
        link_endpoint: None,
        bridge: None,
        link_faults: vec![],
        control_host: None,
    }
}

/// The summary's line on a recording: the file, what it holds, what the
/// recorder lost, and whether it died.
fn recording_line(rec: &crate::record::RecordingReport) -> String {
    let n = |k: &str| -> u64 {
        rec.stats
            .as_ref()
            .and_then(|s| s[k].as_object())
            .map_or(0, |m| m.values().filter_map(|v| v.as_u64()).sum())
    };
    let died = match &rec.died {
        Some((t, how)) => format!(
            "; the recorder died at {t:.2} s ({how}), its file is read up to its last flush"
        ),
        None => String::new(),
    };
    let error = rec
        .stats
        .as_ref()
        .and_then(|s| {
            s["write_error"]
                .as_str()
                .map(|e| format!("; write error: {e}"))
        })
        .unwrap_or_default();
    format!(
        "recorded {}: {} messages, {} lost{died}{error}",
        rec.file,
        n("written"),
        n("lost")
    )
}

/// On two hosts: each host's members and restarts.
fn hosts_line(r: &RunReport) -> Option<String> {
    r.host?;
    let restarts = |m: &BTreeMap<String, u32>| m.values().sum::<u32>();
    let mut line = format!(
        "hosts: cell {} (restarts {})",
        r.members.join(", "),
        restarts(&r.restarts)
    );
    if let Some(e) = &r.link_endpoint {
        line = format!("{line}; linked on {e}");
    }
    if let Some(c) = &r.control_host {
        let members: Vec<&str> = c["members"]
            .as_array()
            .map(|a| a.iter().filter_map(|v| v.as_str()).collect())
            .unwrap_or_default();
        let rs: u64 = c["restarts"]
            .as_object()
            .map_or(0, |o| o.values().filter_map(|v| v.as_u64()).sum());
        line += &format!("; control {} (restarts {rs})", members.join(", "));
        if let Some(e) = c["error"].as_str() {
            line += &format!("; {e}");
        }
    }
    Some(line)
}

/// Prints the run's summary on stdout: one line with the figures, then a
/// line per fault and per notable count; with `verbose`, the tracker and
/// the changeovers and where the figures went.
pub fn print_summary(r: &RunReport, verbose: bool, figures: Option<&std::path::Path>) {
    if r.host == Some(crate::hosts::Host::Control) {
        // The cell's supervisor has the cycles; this host has its members.
        if verbose || r.failure.is_some() {
            vm_node::outln!(
                "control host: {} ({:.1} s), members {}, restarts {}",
                r.ended,
                r.wall_s,
                r.members.join(", "),
                r.restarts.values().sum::<u32>()
            );
        }
        return;
    }
    let e = &r.e2e_latency_us;
    vm_node::outln!(
        "{}{}: {} ({:.1} s), {} cycles at {} µs, {} deadline misses ({:.3} %), e2e p50 {:.0} µs p99 {:.0} µs max {:.0} µs, {} collisions, min clearance {:.1} mm, goal reached: {} ({} goals), final error {:.3} px, restarts {}",
        r.scenario,
        if r.bare { " (bare chain)" } else { "" },
        r.ended,
        r.wall_s,
        r.cycles,
        r.period_us,
        r.deadline_misses,
        100.0 * r.deadline_miss_rate,
        e.p50,
        e.p99,
        e.max,
        r.collisions,
        r.min_clearance_m * 1e3,
        r.goal_reached,
        r.goals_reached,
        r.final_error_px,
        r.restarts.values().sum::<u32>(),
    );
    if let Some(line) = hosts_line(r) {
        vm_node::outln!("{line}");
    }
    let control_faults = r.control_host.as_ref().and_then(|c| c["faults"].as_array());
    for f in control_faults.into_iter().flatten() {
        let ms = |k: &str| {
            f[k].as_f64()
                .map_or("-".to_string(), |v| format!("{v:.0} ms"))
        };
        vm_node::outln!(
            "fault {} (control host): detected after {}, restarted after {}",
            f["fault"].as_str().unwrap_or("?"),
            ms("detected_after_ms"),
            ms("restarted_after_ms")
        );
    }
    for f in &r.link_faults {
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1} ms"));
        vm_node::outln!(
            "fault {} (by {}): first miss after {} ({} µs past its deadline), {} cycles missed ({} acted on a late command), closed in time again {} after the restore; {} collisions",
            f.fault,
            f.by,
            ms(f.held_after_ms),
            f.hold_past_deadline_us
                .map_or("-".to_string(), |v| format!("{v:.0}")),
            f.missed_cycles,
            f.late_cycles,
            ms(f.recovered_after_ms),
            f.collisions_after
        );
    }
    for f in &r.faults {
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0} ms"));
        vm_node::outln!(
            "fault {}: detected after {}, restarted after {}, back after {}{}{}",
            f.fault,
            ms(f.detected_after_ms),
            ms(f.restarted_after_ms),
            ms(f.recovered_after_ms),
            f.stale_after_cycles
                .map_or(String::new(), |c| format!(", stale after {c} cycle(s)")),
            match (f.map_switch_after_cycles, f.map_after) {
                (Some(c), Some(m)) => format!(
                    ", map {} to map {m} after {c} cycle(s) ({} in time)",
                    f.map_before,
                    f.map_switch_after_commands.unwrap_or(0)
                ),
                _ => String::new(),
            }
        );
    }
    if let Some(rec) = &r.recording {
        vm_node::outln!("{}", recording_line(rec));
    }
    let drops: Vec<String> = r
        .dropped_messages
        .iter()
        .filter(|(_, d)| d.other_run + d.wrong_sender + d.malformed > 0)
        .map(|(k, d)| format!("{k} {}/{}/{}", d.other_run, d.wrong_sender, d.malformed))
        .collect();
    if !drops.is_empty() {
        vm_node::outln!(
            "dropped messages (another run / unexpected sender / malformed): {}",
            drops.join(", ")
        );
    }
    if r.map_switches > 0 {
        vm_node::outln!("map switches after a lost camera: {}", r.map_switches);
    }
    if r.goals_attempted > 1 || r.goals_unreachable + r.goals_timed_out > 0 {
        vm_node::outln!(
            "goals: {} attempted, {} reached, {} unreachable, {} timed out; of the {} a map can see whole (ground truth, the arm aside), {} reached",
            r.goals_attempted,
            r.goals_reached,
            r.goals_unreachable,
            r.goals_timed_out,
            r.goals_a_map_sees,
            r.goals_a_map_sees_reached
        );
        let mut why: BTreeMap<&str, usize> = BTreeMap::new();
        for g in r.goals.iter().filter(|g| g.reason.is_some()) {
            *why.entry(g.reason.unwrap_or("?")).or_default() += 1;
        }
        for (reason, k) in why {
            vm_node::outln!("  {k} × {reason}");
        }
    }
    if r.top_stale_cycles > 0 {
        vm_node::outln!(
            "camera 3 stale in {} commanded cycles; the command moved in {} of them (largest {:.4}°)",
            r.top_stale_cycles, r.moved_on_stale_top, r.max_motion_on_stale_top_deg
        );
    }
    if let Some(l) = &r.learned {
        vm_node::outln!(
            "learned online: mean error {:.3} px over {} test targets, {} colliding poses; while learning {} collision ticks ({:.1} per 1,000 targets), min clearance {:.1} mm",
            l["mean_error_px"].as_f64().unwrap_or(f64::NAN),
            l["targets"],
            l["colliding_poses"],
            r.collisions,
            r.learn_collisions_per_1000_targets.unwrap_or(f64::NAN),
            r.min_clearance_m * 1e3,
        );
    }
    if r.failure.is_some() {
        return; // the caller says why, and exits non-zero
    }
    if verbose {
        let t = &r.tick_late_us;
        vm_node::outln!(
            "servo woke late by p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs (the machine's share); {} misses in {} run(s), longest {}; cycles on {}, idle CPUs {}",
            t.p50,
            t.p99,
            t.max,
            r.deadline_misses,
            r.miss_runs,
            r.longest_miss_run,
            r.cycle_cpu.map_or("any CPU".to_string(), |c| format!("CPU {c}")),
            if r.idle_poll { "polling" } else { "sleeping" },
        );
    }
    if verbose && !r.bare {
        vm_node::outln!(
            "tracker error {:.4} px mean, {:.4} px max over {} markers; changeovers {} (largest jump {:.2}°)",
            r.tracker_error_px.mean,
            r.tracker_error_px.max,
            r.tracker_error_px.count,
            r.changeovers,
            r.max_joint_jump_deg_at_changeover
        );
        let (f, ex) = (&r.frames, &r.execution_us);
        let p50 = |k: &str| ex.get(k).map_or(0.0, |p| p.p50);
        vm_node::outln!(
            "frames: {} rendered ahead (p50 {:.1} µs each, off the cycle), {} at their tick; camera work on the cycle p50 {:.1} µs{}",
            f.ahead,
            p50("camera_ahead"),
            f.at_tick,
            p50("camera"),
            if r.render_ahead { "" } else { " (render_ahead off)" },
        );
        if let Some(f) = figures {
            vm_node::outln!("figures: {}/camera{{1,2,3}}-run.png", f.display());
        }
    }
}

pub use vm_node::writable::{check_writable_dir, check_writable_file};

#[cfg(test)]
mod tests {
    use crate::group::EventKind;

    #[test]
    fn event_kinds_serialize_as_the_report_always_named_them() {
        for (k, name) in [
            (EventKind::Exited, "exited"),
            (EventKind::Hung, "hung"),
            (EventKind::Restarted, "restarted"),
            (EventKind::GaveUp, "gave-up"),
            (EventKind::Injected, "injected"),
        ] {
            assert_eq!(serde_json::to_string(&k).unwrap(), format!("\"{name}\""));
        }
    }
}
