//! The group on two hosts (`supervisor run --split`): the cell's
//! supervisor and the control host's, each with its members and a Zenoh
//! bridge, on this machine (a Unix socket between them). Start-up, the
//! goal, the merged report, and the link cut and delayed.

use crate::group::{context, Isolated};
use std::time::Duration;

/// `two-map` split over two hosts, with `extra` arguments.
fn split_two_map(tag: &str, extra: &[&str]) -> (i32, String, serde_json::Value, Isolated) {
    let maps = crate::shared_map_file();
    // Two supervisors, two bridges and the members: the machine to itself.
    let run = Isolated::exclusive(tag);
    let mut args = vec![
        "--split",
        "--scenario",
        "two-map",
        "--timeout-s",
        "60",
        "--maps",
        maps.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let (code, out, err, r) = run.supervisor(&args, Duration::from_secs(150));
    (code, format!("{out}{err}"), r, run)
}

/// The members of the control host, as its report lists them.
fn control_members(r: &serde_json::Value) -> Vec<String> {
    r["control_host"]["members"]
        .as_array()
        .map(|a| a.iter().map(|v| v.as_str().unwrap().to_string()).collect())
        .unwrap_or_default()
}

/// What the cell's bridge moved on `service` in `way` (`incoming`,
/// `outgoing`).
fn moved(r: &serde_json::Value, way: &str, service: &str) -> u64 {
    r["bridge"][way][format!("visuomotor/v1/{service}")]["moved"]
        .as_u64()
        .unwrap_or(0)
}

/// Asserts that the run and the control host's left nothing running or
/// mapped.
fn assert_both_clean(run: &Isolated) {
    run.assert_clean();
    let ctl = format!("{}ctl_", run.prefix);
    let shm = vm_ipc::shm_files(&ctl);
    assert!(
        shm.is_empty(),
        "the control host left shared memory: {shm:?}"
    );
}

#[test]
fn a_split_group_reaches_the_goal_and_reports_both_hosts() {
    let (code, out, r, run) = split_two_map("split", &[]);
    assert_eq!(code, 0, "{out}");
    assert_eq!(r["ended"], "goal reached", "{}", context(&r));
    assert_eq!(r["collisions"], 0, "{r}");
    assert!(r["final_error_px"].as_f64().unwrap() <= 0.01, "{r}");
    // The state crosses the link ahead of the frames that show it; the
    // controller pairs each observation with its own tick's state. Paired
    // with the newest, 5-8 % of a loaded debug run's commands were from a
    // newer tick (0-0.1 % once paired; 2 % leaves room for lost states).
    let (other, cycles) = (
        r["states_of_other_ticks"].as_u64().unwrap(),
        r["cycles"].as_u64().unwrap(),
    );
    assert!(
        other * 50 <= cycles,
        "{other} of {cycles} commands from another tick's state: {}",
        context(&r)
    );
    assert_eq!(r["host"], "cell");
    let cell: Vec<&str> = r["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(
        cell,
        ["servo", "camera1", "camera2", "camera3", "tracker", "bridge"]
    );
    assert_eq!(control_members(&r), ["bridge", "controller"], "{r}");
    assert_eq!(
        r["control_host"]["ended"], "stopped by signal (SIGTERM)",
        "{r}"
    );
    // Both maps were used: the route crossed from one map to the other.
    assert_eq!(r["maps_used"], serde_json::json!([2, 1]), "{r}");
    // The loop closed over the link, and the planner had the obstacle
    // views (three a request; frames never crossed).
    let cmds = moved(&r, "incoming", "joint_command");
    assert!(cmds as f64 >= 0.5 * r["cycles"].as_f64().unwrap(), "{r}");
    let views = moved(&r, "outgoing", "obstacle_view");
    assert!(views >= 3 && views.is_multiple_of(3), "{views} views: {r}");
    assert!(
        r["bridge"]["outgoing"]
            .as_object()
            .unwrap()
            .keys()
            .all(|k| !k.contains("camera_frame")),
        "{r}"
    );
    for way in ["incoming", "outgoing"] {
        for (k, c) in r["bridge"][way].as_object().unwrap() {
            assert_eq!(c["rejected"], serde_json::json!([0, 0, 0, 0]), "{k}: {r}");
        }
    }
    // Over a link the servo acts on a late command only if it is young
    // enough (20 ms at 1 kHz: 20 ticks).
    assert!(
        r["late_command_age_max_ticks"].as_u64().unwrap() <= 20,
        "{r}"
    );
    assert_both_clean(&run);
}

#[test]
fn a_cut_link_holds_the_arm_and_the_goal_is_reached_once_it_is_back() {
    // In a network namespace where the machine allows it (the cut then
    // takes the veth pair down), else on a Unix socket.
    let (code, out, r, run) = split_two_map(
        "cut",
        &["--netns", "--inject", "cut:link@moving+0.2s+200ms"],
    );
    assert_eq!(code, 0, "{out}");
    assert_eq!(r["ended"], "goal reached", "{}", context(&r));
    assert_eq!(r["collisions"], 0, "{r}");
    let f = &r["link_faults"][0];
    assert_eq!(f["fault"], "cut:link@moving+0.2s+200ms", "{r}");
    // Where the machine lets the supervisor make a network namespace the
    // link is TCP over a veth pair, which the cut takes down; else the
    // bridges cut it.
    let by = f["by"].as_str().unwrap();
    match r["link_endpoint"].as_str().unwrap().starts_with("tcp/") {
        true => assert_eq!(by, "the veth pair", "{r}"),
        false => assert_eq!(by, "the bridge", "{r}"),
    }
    // The cut takes when the bridge next reads its control file (every
    // 5 ms); the servo holds at the first deadline after that, at its own
    // tick: how late that tick woke is the machine's, a period at most
    // here unless the machine stood still.
    let held = f["held_after_ms"].as_f64().expect("the servo held");
    assert!(held < 50.0, "held {held} ms after the cut: {f}");
    let past = f["hold_past_deadline_us"].as_f64().unwrap();
    assert!(past < 2_000.0, "held {past} µs past the deadline: {f}");
    // About 200 cycles without a command, none acted on late (nothing
    // crosses a cut link, so nothing stale is waiting when it is back).
    let missed = f["missed_cycles"].as_u64().unwrap();
    assert!((150..=600).contains(&missed), "{missed} missed: {f}");
    assert_eq!(f["collisions_after"], 0, "{f}");
    let back = f["recovered_after_ms"]
        .as_f64()
        .expect("the loop closed again");
    assert!(
        back < 200.0,
        "closed again {back} ms after the restore: {f}"
    );
    assert!(
        r["late_command_age_max_ticks"].as_u64().unwrap() <= 20,
        "{r}"
    );
    assert_both_clean(&run);
}

#[test]
fn a_delayed_link_is_survived_on_late_commands() {
    let (code, out, r, run) = split_two_map("delay", &["--inject", "delay:link@moving+0.2s+5ms"]);
    assert_eq!(code, 0, "{out}");
    assert_eq!(r["ended"], "goal reached", "{}", context(&r));
    assert_eq!(r["collisions"], 0, "{r}");
    let f = &r["link_faults"][0];
    // From then on every command comes after its deadline: each such
    // cycle is a miss, and the servo moves on the late commands (5 or 6
    // ticks old), never on one older than the age allows. A tick with no
    // newer late command (they come in bunches on a loaded machine) is a
    // miss without one: 667 of 849 misses were acted on once in a soak run
    // beside a CPU hog, so half, which a servo that ignores them fails.
    let missed = f["missed_cycles"].as_u64().unwrap();
    let late = f["late_cycles"].as_u64().unwrap();
    assert!(missed >= 100, "{f}");
    assert!(
        late as f64 >= 0.5 * missed as f64,
        "{late} of {missed} late: {f}"
    );
    let age = r["late_command_age_max_ticks"].as_u64().unwrap();
    assert!(
        (5..=20).contains(&age),
        "acted on a command {age} ticks old: {r}"
    );
    assert_both_clean(&run);
}

#[test]
fn a_control_host_needs_the_cells_run_id() {
    let run = Isolated::new("noid");
    let (code, _, err, _) = run.supervisor(
        &["--host", "control", "--scenario", "two-map"],
        Duration::from_secs(30),
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--run-id"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    run.assert_clean();
}

#[test]
fn a_killed_bridge_is_restarted_and_the_link_comes_back() {
    // On a Unix socket (the link where no network namespace can be made).
    let sock = std::env::temp_dir().join(format!("vm-link-{}-kbr.sock", std::process::id()));
    let ep = format!("unixsock-stream/{}", sock.display());
    let (code, out, r, run) = split_two_map(
        "kbr",
        &[
            "--inject",
            "kill:bridge@moving+0.2s",
            "--link-endpoint",
            &ep,
        ],
    );
    let _ = std::fs::remove_file(&sock);
    assert_eq!(r["link_endpoint"], ep.as_str(), "{r}");
    assert_eq!(code, 0, "{out}");
    assert_eq!(r["ended"], "goal reached", "{}", context(&r));
    assert_eq!(r["collisions"], 0, "{r}");
    assert_eq!(r["restarts"]["bridge"], 1, "{r}");
    let f = &r["faults"][0];
    assert!(f["restarted_after_ms"].as_f64().is_some(), "{f}");
    // Back once the control host's bridge has reconnected (it retries
    // every 20 ms at first, at most every 200 ms).
    let back = f["recovered_after_ms"]
        .as_f64()
        .expect("the loop closed again");
    assert!(
        back < 2_000.0,
        "the loop closed again {back} ms after the kill: {f}"
    );
    assert_both_clean(&run);
}

#[test]
fn the_control_hosts_supervisor_restarts_its_controller() {
    // The cell's supervisor hands a fault on the controller to the control
    // host's, which runs it.
    let (code, out, r, run) = split_two_map("kctl", &["--inject", "kill:controller@moving+0.2s"]);
    assert_eq!(code, 0, "{out}");
    assert_eq!(r["ended"], "goal reached", "{}", context(&r));
    assert_eq!(r["collisions"], 0, "{r}");
    let c = &r["control_host"];
    assert_eq!(c["restarts"]["controller"], 1, "{r}");
    assert_eq!(
        c["faults"][0]["fault"], "kill:controller@moving+0.2s",
        "{r}"
    );
    assert!(
        c["faults"][0]["restarted_after_ms"].as_f64().is_some(),
        "{r}"
    );
    assert_both_clean(&run);
}
