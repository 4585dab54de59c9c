//! The process group through the supervisor binary: each test has its own
//! iceoryx2 prefix and root, is bounded in time, and checks that nothing is
//! left behind (no process, no shared memory, no live node).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

/// Where cargo put the process binaries (next to this test's `deps/`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
    for b in [
        "supervisor",
        "servo_sim",
        "camera_sim",
        "tracker",
        "som_controller",
        "recorder",
    ] {
        assert!(
            dir.join(b).exists(),
            "{} is missing: run the tests with `cargo test --workspace`",
            dir.join(b).display()
        );
    }
    dir
}

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The machine's share the multi-process tests of this binary take: a run
/// of the group takes one slot, a run that would starve a second group (the
/// online learner: a CPU-bound thread beside the members) takes all. With
/// the harness's default of one test thread per core, at most two groups run
/// side by side.
const SLOTS: u32 = 2;

static FREE: (Mutex<u32>, Condvar) = (Mutex::new(SLOTS), Condvar::new());

/// Slots held until dropped.
pub struct Slots(u32);

impl Slots {
    /// Waits for `n` slots.
    fn take(n: u32) -> Self {
        let (lock, cv) = &FREE;
        let mut free = lock.lock().unwrap_or_else(|e| e.into_inner());
        while *free < n {
            free = cv.wait(free).unwrap_or_else(|e| e.into_inner());
        }
        *free -= n;
        Self(n)
    }
}

impl Drop for Slots {
    fn drop(&mut self) {
        let (lock, cv) = &FREE;
        *lock.lock().unwrap_or_else(|e| e.into_inner()) += self.0;
        cv.notify_all();
    }
}

/// What a failed group test prints besides its own message: how the
/// members were scheduled and watched, how close each came to a hang
/// verdict, and what happened to them.
pub fn context(r: &serde_json::Value) -> String {
    let sched = match r["realtime_priority"].as_u64() {
        Some(0) => "normal scheduling".to_string(),
        Some(p) => format!("SCHED_FIFO {p}"),
        None => "no report".to_string(),
    };
    format!(
        "{sched}; heartbeat deadline {} ms, longest gaps (ms) {}; deadline misses {}; events {}",
        r["heartbeat_deadline_ms"], r["heartbeat_gap_ms"], r["deadline_miss_rate"], r["events"]
    )
}

/// Whether the members ran under `SCHED_FIFO`. The tight timing bounds of
/// the tests hold only then. Run by a user who may not use it (CI may), the
/// members compete with everything else for the CPU: as a normal user in
/// debug, every cycle-timing bound failed now and then beside a CPU hog, and
/// the hop counts even without one. Those tests then take looser bounds,
/// each named where it is used.
pub fn realtime(r: &serde_json::Value) -> bool {
    r["realtime_priority"].as_u64().unwrap_or(0) > 0
}

/// Asserts that no member was restarted, with the context if one was.
pub fn assert_no_restarts(r: &serde_json::Value) {
    for (p, n) in r["restarts"].as_object().expect("a report").iter() {
        assert_eq!(n, 0, "{p} restarted: {}", context(r));
    }
}

/// The heartbeat deadline of the group tests, ms. The product's default is
/// 100 ms (30 ms on a machine whose cores the group has to itself). On a shared 2-vCPU VM
/// under load the whole machine stops for tens of milliseconds now and then
/// (17-919 ms were measured beside a CPU hog), and one vCPU alone stops
/// for 30 ms and more: a member held up that long is not hung. The tests
/// that time a hang verdict compare it with this deadline.
pub const HEARTBEAT_DEADLINE_MS: &str = "250";

/// Waits for `child` to exit, at most `limit`; past that it is killed and
/// the test fails, naming `what`.
pub fn wait_bounded(
    child: &mut std::process::Child,
    limit: Duration,
    what: &str,
) -> std::process::ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} ran longer than {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// One isolated run of the group.
pub struct Isolated {
    pub prefix: String,
    pub root: PathBuf,
    _slots: Slots,
}

impl Isolated {
    /// A run that shares the machine with one other.
    pub fn new(tag: &str) -> Self {
        Self::with_slots(tag, 1)
    }

    /// A run that has the machine to itself (among this binary's tests).
    pub fn exclusive(tag: &str) -> Self {
        Self::with_slots(tag, SLOTS)
    }

    fn with_slots(tag: &str, n: u32) -> Self {
        let _slots = Slots::take(n);
        let prefix = format!("vmt{}{tag}_", std::process::id());
        let root = std::env::temp_dir().join(format!("vm-iox-{}-{tag}", std::process::id()));
        Self {
            prefix,
            root,
            _slots,
        }
    }

    /// Where `supervisor run` writes this run's report.
    fn report_path(&self) -> PathBuf {
        self.root.with_extension("report.json")
    }

    /// `supervisor run` with `args` on this run's prefix and root, writing
    /// its report to [`Self::report_path`], quiet, without figures.
    pub fn supervisor_command(&self, args: &[&str]) -> Command {
        let mut cmd = self.supervisor_command_loud(args);
        cmd.arg("--quiet");
        cmd
    }

    /// [`Self::supervisor_command`] with the status line and the goal lines
    /// (not `--quiet`).
    pub fn supervisor_command_loud(&self, args: &[&str]) -> Command {
        let mut cmd = self.supervisor_command_figures(args, None);
        cmd.arg("--no-figures");
        cmd
    }

    /// [`Self::supervisor_command_loud`] writing its figures into `figures`
    /// (`None`: neither figures nor `--no-figures`).
    pub fn supervisor_command_figures(&self, args: &[&str], figures: Option<&Path>) -> Command {
        let mut cmd = Command::new(bin_dir().join("supervisor"));
        cmd.arg("run").args(args);
        if let Some(f) = figures {
            cmd.arg("--figures").arg(f);
        }
        cmd.args([
            "--ipc-prefix",
            &self.prefix,
            "--ipc-root",
            self.root.to_str().unwrap(),
        ])
        .args([
            "--report",
            self.report_path().to_str().unwrap(),
            "--heartbeat-deadline-ms",
            HEARTBEAT_DEADLINE_MS,
        ])
        .current_dir(repo());
        cmd
    }

    /// Runs `supervisor run` with `args`, killing it after `limit`.
    pub fn supervisor(
        &self,
        args: &[&str],
        limit: Duration,
    ) -> (i32, String, String, serde_json::Value) {
        let report = self.report_path();
        let mut child = self
            .supervisor_command(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("supervisor starts");
        // Drained while it runs: the members log to the same stderr, and a
        // full pipe would hold the run up until the limit.
        let drain = |mut pipe: Box<dyn std::io::Read + Send>| {
            std::thread::spawn(move || {
                use std::io::Read;
                let mut buf = Vec::new();
                let _ = pipe.read_to_end(&mut buf);
                buf
            })
        };
        let stdout = drain(Box::new(child.stdout.take().expect("piped")));
        let stderr = drain(Box::new(child.stderr.take().expect("piped")));
        let status = wait_bounded(&mut child, limit, "supervisor");
        let (stdout, stderr) = (stdout.join().unwrap(), stderr.join().unwrap());
        let json = std::fs::read_to_string(&report)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(serde_json::Value::Null);
        let _ = std::fs::remove_file(&report);
        (
            status.code().unwrap_or(-1),
            String::from_utf8_lossy(&stdout).into_owned(),
            String::from_utf8_lossy(&stderr).into_owned(),
            json,
        )
    }

    /// Waits for a supervisor started in the background, asserts that it
    /// succeeded (printing its stderr if not), and returns its report.
    pub fn report_of(&self, sup: std::process::Child) -> serde_json::Value {
        let out = sup.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = std::fs::read_to_string(self.report_path()).unwrap();
        let _ = std::fs::remove_file(self.report_path());
        serde_json::from_str(&text).unwrap()
    }

    /// Processes still running with this run's prefix in their environment.
    pub fn leftover_processes(&self) -> Vec<u32> {
        let needle = format!("{}={}", vm_ipc::ENV_PREFIX, self.prefix);
        let mut out = Vec::new();
        for e in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            if let Ok(env) = std::fs::read(e.path().join("environ")) {
                if env.split(|&b| b == 0).any(|v| v == needle.as_bytes()) {
                    out.push(pid);
                }
            }
        }
        out
    }

    pub fn ipc_config(&self) -> vm_ipc::IceoryxConfig {
        vm_ipc::run_config(&self.prefix, Some(self.root.to_str().unwrap())).unwrap()
    }

    /// The supervisor's run lock of this prefix.
    pub fn lock_path(&self) -> PathBuf {
        supervisor::lock::lock_path(Path::new(supervisor::lock::LOCK_DIR), &self.prefix)
    }

    /// Asserts that the run left nothing behind.
    pub fn assert_clean(&self) {
        let procs = self.leftover_processes();
        assert!(procs.is_empty(), "processes left running: {procs:?}");
        assert!(!self.lock_path().exists(), "the run lock was left");
        let alive = vm_ipc::alive_nodes(&self.ipc_config());
        assert_eq!(alive, 0, "live iceoryx2 nodes left");
        let shm = vm_ipc::shm_files(&self.prefix);
        assert!(shm.is_empty(), "shared memory left: {shm:?}");
    }
}

impl Drop for Isolated {
    fn drop(&mut self) {
        for pid in self.leftover_processes() {
            // SAFETY: plain syscall.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        }
        vm_ipc::remove_run_files(&self.prefix, Some(self.root.to_str().unwrap()));
        // A killed supervisor's (unlocked) file; no supervisor of this
        // prefix is left to hold it.
        let _ = std::fs::remove_file(self.lock_path());
    }
}

#[test]
fn the_group_starts_runs_and_stops_leaving_nothing_behind() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("idle");
    let (code, out, err, r) = run.supervisor(
        &[
            "--scenario",
            "idle",
            "--duration-s",
            "1.5",
            "--maps",
            maps.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, 0, "{out}{err}");
    let cycles = r["cycles"].as_u64().unwrap();
    assert!(
        cycles >= 1000,
        "only {cycles} cycles in 1.5 s at 1 kHz: {out}"
    );
    assert_eq!(r["collisions"], 0);
    assert_no_restarts(&r);
    // Cycles whose command came in time (a missed cycle has none), and
    // the misses. Timing is the benchmarks' to measure; here only a loop
    // that keeps its period at all (a stage slower than the period misses
    // every cycle). The README gives 0.15-0.23 % misses at 1 kHz in
    // release on an idle machine. A debug build beside a second group on
    // two loaded cores misses more: up to 12 % were measured alone on
    // this 2-vCPU VM on a noisy day, 6.6-9.9 % without SCHED_FIFO beside a
    // CPU hog on each core, and a 90 % share failed here once in seven
    // soak runs. So 75 % and 25 %, with or without SCHED_FIFO.
    let e2e = &r["e2e_latency_us"];
    let share = 75;
    assert!(
        e2e["count"].as_u64().unwrap() >= cycles * share / 100,
        "{e2e}: {}",
        context(&r)
    );
    let misses = r["deadline_miss_rate"].as_f64().unwrap();
    assert!(
        misses <= 0.25,
        "{:.2} % misses: {}",
        100.0 * misses,
        context(&r)
    );
    for hop in [
        "servo_to_camera",
        "camera_to_tracker",
        "tracker_to_controller",
        "controller_to_servo",
    ] {
        let h = &r["hops"][hop];
        assert!(
            h["count"].as_u64().unwrap() >= cycles * share / 100,
            "{hop}: {h}"
        );
    }
    // Every tick's wake-up lateness is measured; misses come in runs.
    let late = &r["tick_late_us"];
    assert!(late["count"].as_u64().unwrap() >= cycles * 9 / 10, "{late}");
    let (misses, runs) = (
        r["deadline_misses"].as_u64().unwrap(),
        r["miss_runs"].as_u64().unwrap(),
    );
    assert!(
        runs <= misses && (misses == 0) == (runs == 0),
        "{misses} misses in {runs} runs"
    );
    assert!(r["longest_miss_run"].as_u64().unwrap() <= misses);
    // Idle CPUs poll where the supervisor may ask for it (root). (Opening
    // the device without writing asks for nothing.)
    let may = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .is_ok();
    assert_eq!(r["idle_poll"].as_bool(), Some(may), "{}", context(&r));
    // With two or more CPUs, every member's cycle runs on the last one
    // (group.cycle_cpu = "auto").
    let cpus = vm_ipc::cpus_allowed(0).unwrap();
    if cpus.len() >= 2 {
        assert_eq!(r["cycle_cpu"].as_u64(), cpus.last().map(|&c| c as u64));
        assert_eq!(r["members_on_cycle_cpu"], 6, "{}", context(&r));
    } else {
        assert!(r["cycle_cpu"].is_null());
    }
    // Each member's heartbeat kept well inside its deadline.
    let deadline = r["heartbeat_deadline_ms"].as_f64().unwrap();
    for (p, gap) in r["heartbeat_gap_ms"].as_object().unwrap() {
        let gap = gap.as_f64().unwrap();
        assert!(
            gap > 0.0 && gap < deadline,
            "{p}: gap {gap} ms: {}",
            context(&r)
        );
    }
    run.assert_clean();
}

/// Figures that cannot be written at the end of a run (here the directory
/// replaced by a file during it; a full disk is the same) cost the figures,
/// not the report: before, the error dropped the report with them. The
/// report says why, and the exit code is 1.
#[test]
fn figures_that_cannot_be_written_leave_the_report_and_exit_1() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("figfail");
    let dir = run.root.with_extension("figures");
    let _ = std::fs::remove_dir_all(&dir);
    let child = run
        .supervisor_command_figures(
            &[
                "--scenario",
                "random",
                "--duration-s",
                "3",
                "--quiet",
                "--maps",
                maps.to_str().unwrap(),
            ],
            Some(&dir),
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("supervisor starts");
    // The check before the run made the directory; take it away once the
    // check is over. The directory appears before the check writes its
    // probe into it, so waiting for the directory alone let a loaded
    // machine remove it in between, and the run was refused (exit 2; seen
    // once in a soak run). The run's shared memory under the ipc root is
    // made only after every argument was checked.
    let t = Instant::now();
    while !(dir.is_dir() && run.root.exists()) && t.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::write(&dir, "not a directory").unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let _ = std::fs::remove_file(&dir);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("the figures were not written"), "{err}");
    let text = std::fs::read_to_string(run.report_path()).expect("the report is written");
    let _ = std::fs::remove_file(run.report_path());
    let r: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(r["figures_error"].is_string(), "{}", context(&r));
    assert!(r["cycles"].as_u64().unwrap() >= 1000, "{}", context(&r));
    run.assert_clean();
}

/// Ctrl-C, `kill`, and the terminal or SSH session closing (SIGHUP, whose
/// default action ended the supervisor on the spot, leaving the run's
/// shared memory and no report): each stops the run as its end would, with
/// the report naming the signal and nothing left behind.
#[test]
fn a_stop_signal_ends_the_run_with_its_report_and_nothing_left() {
    let maps = crate::shared_map_file();
    for (sig, name) in [
        (libc::SIGHUP, "SIGHUP"),
        (libc::SIGINT, "SIGINT"),
        (libc::SIGTERM, "SIGTERM"),
    ] {
        let run = Isolated::new(&format!("sig{sig}"));
        let mut child = run
            .supervisor_command(&[
                "--scenario",
                "random",
                "--duration-s",
                "60",
                "--maps",
                maps.to_str().unwrap(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("supervisor starts");
        std::thread::sleep(Duration::from_secs(4));
        // SAFETY: plain syscall.
        unsafe { libc::kill(child.id() as i32, sig) };
        let what = format!("the supervisor sent {name}");
        let status = wait_bounded(&mut child, Duration::from_secs(30), &what);
        assert_eq!(status.code(), Some(0), "{name}: {status}");
        let text = std::fs::read_to_string(run.report_path())
            .unwrap_or_else(|e| panic!("{name}: no report: {e}"));
        let _ = std::fs::remove_file(run.report_path());
        let r: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(
            r["ended"],
            format!("stopped by signal ({name})"),
            "{}",
            context(&r)
        );
        // The group was up and cycling when the signal came.
        assert!(
            r["cycles"].as_u64().unwrap() >= 500,
            "{name}: {}",
            context(&r)
        );
        assert_eq!(r["collisions"], 0, "{name}: {}", context(&r));
        run.assert_clean();
    }
}

/// `supervisor run … | head`, or a terminal closed under it: its stdout and
/// stderr go away. Rust's `println!`/`eprintln!` (and tracing's report of a
/// failed write) panic on the broken pipe, which killed the supervisor at
/// its next line and left the run's shared memory behind. The run must go
/// on to its end, its members (which share that stderr) unharmed, and
/// write its report.
#[test]
fn a_run_whose_output_pipes_close_goes_on_to_its_end() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("epipe");
    let mut child = run
        .supervisor_command_loud(&[
            "--scenario",
            "random",
            "--seed",
            "3",
            "--duration-s",
            "3",
            "--maps",
            maps.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("supervisor starts");
    // Closed before the group is up: every line it and its members write
    // (the status line each second, the goals, the controller's states)
    // meets a closed pipe.
    drop(child.stdout.take());
    drop(child.stderr.take());
    let status = wait_bounded(&mut child, Duration::from_secs(60), "supervisor");
    assert_eq!(status.code(), Some(0), "{status}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.report_path()).unwrap()).unwrap();
    let _ = std::fs::remove_file(run.report_path());
    assert!(r["cycles"].as_u64().unwrap() >= 2000, "{}", context(&r));
    assert!(r["goals_reached"].as_u64().unwrap() >= 1, "{}", context(&r));
    assert_no_restarts(&r);
    run.assert_clean();
}

#[test]
fn the_two_map_scenario_through_the_group_reaches_the_goal_without_collision() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("twomap");
    let (code, out, err, r) = run.supervisor(
        &[
            "--scenario",
            "two-map",
            "--timeout-s",
            "60",
            "--maps",
            maps.to_str().unwrap(),
        ],
        Duration::from_secs(120),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(r["ended"], "goal reached", "{r}");
    assert_eq!(r["goal_reached"], true);
    assert_eq!(r["collisions"], 0, "{r}");
    assert_no_restarts(&r);
    // The README: 52 mm, 0.002 px, map 2 then map 1 with a 0.65 deg jump,
    // the tracker 0.006 px mean and 0.016 px at most.
    let clear_mm = r["min_clearance_m"].as_f64().unwrap() * 1e3;
    assert!(clear_mm >= 45.0, "min clearance {clear_mm:.1} mm");
    let err_px = r["final_error_px"].as_f64().unwrap();
    assert!(err_px <= 0.01, "final error {err_px} px");
    if realtime(&r) {
        assert_eq!(r["maps_used"], serde_json::json!([2, 1]), "{r}");
    } else {
        // Stale frames may hand a leg to the other map and back.
        let used = r["maps_used"].as_array().unwrap();
        assert!(
            used.first() == Some(&2.into()) && used.last() == Some(&1.into()),
            "{r}"
        );
    }
    assert!(r["changeovers"].as_u64().unwrap() >= 1, "{r}");
    let jump = r["max_joint_jump_deg_at_changeover"].as_f64().unwrap();
    assert!(jump <= 1.0, "changeover jump {jump} deg");
    let t = &r["tracker_error_px"];
    assert!(t["count"].as_u64().unwrap() > 100);
    assert!(t["mean"].as_f64().unwrap() <= 0.02, "tracker error {t}");
    assert!(t["max"].as_f64().unwrap() <= 0.05, "tracker error {t}");
    // Frames are rendered ahead (group.render_ahead) but for the ticks
    // whose state changed after it was published (a command that came
    // late, a new goal), the first, and those whose command left less
    // than render_ahead_min_left of the period: on an idle machine 99 % of
    // them, on one with a busy loop on every core as few as a fifth
    // (1,221 ahead and 4,678 at the tick in one soak run), and on a host
    // so slow that the commands come after 0.4 of the period (an e2e p50
    // of 500-700 us at 1 kHz, seen once) none. Where most came in time,
    // some are.
    let (ahead, at_tick) = (
        r["frames"]["ahead"].as_u64().unwrap(),
        r["frames"]["at_tick"].as_u64().unwrap(),
    );
    let e2e_p50 = r["e2e_latency_us"]["p50"].as_f64().unwrap();
    let period = r["period_us"].as_f64().unwrap();
    if e2e_p50 < 0.3 * period {
        assert!(
            ahead > 100,
            "frames: {ahead} ahead, {at_tick} at the tick, e2e p50 {e2e_p50} us"
        );
    } else {
        eprintln!("e2e p50 {e2e_p50} us: {ahead} frames ahead, {at_tick} at the tick");
    }
    run.assert_clean();
}

/// The named scenarios the two-map test does not run, through the group:
/// `one-map-top` (planned in the top camera with map 1; a camera-1 frame
/// that missed its deadline may hand the leg to map 2 for a cycle and back,
/// as seen once) and `hidden-goal` (camera 1 cannot see the goal: map 2
/// alone plans and drives).
#[test]
fn one_map_top_and_a_goal_camera_1_cannot_see_are_reached_through_the_group() {
    let maps = crate::shared_map_file();
    for (name, first) in [("one-map-top", 1), ("hidden-goal", 2)] {
        let run = Isolated::new(name);
        let (code, out, err, r) = run.supervisor(
            &[
                "--scenario",
                name,
                "--timeout-s",
                "30",
                "--maps",
                maps.to_str().unwrap(),
            ],
            Duration::from_secs(90),
        );
        assert_eq!(code, 0, "{name}: {out}{err}");
        assert_eq!(r["ended"], "goal reached", "{name}: {}", context(&r));
        assert_eq!(r["collisions"], 0, "{name}: {r}");
        let used = r["maps_used"].as_array().unwrap();
        assert_eq!(used[0], first, "{name} planned with another map: {r}");
        if name == "hidden-goal" {
            assert_eq!(used.len(), 1, "{name}: only map 2 sees the goal: {r}");
        }
        let err_px = r["final_error_px"].as_f64().unwrap();
        assert!(err_px <= 0.01, "{name}: final error {err_px} px");
        let clear_mm = r["min_clearance_m"].as_f64().unwrap() * 1e3;
        assert!(clear_mm >= 45.0, "{name}: min clearance {clear_mm:.1} mm");
        // Reached within seconds of the start, not at the timeout.
        let wall = r["wall_s"].as_f64().unwrap();
        assert!(wall <= 10.0, "{name}: reached only after {wall:.1} s");
        assert_no_restarts(&r);
        run.assert_clean();
    }
}

/// The `random` scenario: a new goal each time one is reached.
#[test]
fn the_random_scenario_reaches_goal_after_goal() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("random");
    let (code, out, err, r) = run.supervisor(
        &[
            "--scenario",
            "random",
            "--seed",
            "1",
            "--duration-s",
            "6",
            "--maps",
            maps.to_str().unwrap(),
        ],
        Duration::from_secs(90),
    );
    assert_eq!(code, 0, "{out}{err}");
    // Seed 1 reaches a goal about every 0.6 s in release (8 in 8 s).
    let reached = r["goals_reached"].as_u64().unwrap();
    assert!(reached >= 3, "{reached} goals in 6 s: {}", context(&r));
    assert_eq!(r["collisions"], 0, "{r}");
    // Every goal done is reached or given up with the controller's reason,
    // and no hold lasted a second without one.
    for g in r["goals"].as_array().unwrap() {
        match g["outcome"].as_str().unwrap() {
            "reached" | "in_progress" => {}
            "unreachable" => assert!(g["reason"].is_string(), "{g}"),
            other => panic!("goal {other}: {g}"),
        }
    }
    assert_eq!(r["unexplained_holds"], 0, "{}", context(&r));
    assert_no_restarts(&r);
    run.assert_clean();
}

/// The default config with `extra` appended, in a file of its own.
fn config_with(tag: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("config/default.toml")).unwrap();
    let path = std::env::temp_dir().join(format!("vm-cfg-{}-{tag}.toml", std::process::id()));
    std::fs::write(&path, text + extra).unwrap();
    path
}

#[test]
fn a_goal_inside_the_obstacle_is_reported_unreachable_within_a_second_and_the_run_exits_1() {
    let maps = crate::shared_map_file();
    let cfg = config_with(
        "in-obstacle",
        "\n[[scenarios]]\nname = \"in-obstacle\"\nstart_m = [0.44, 0.13, 0.123]\ngoal_m = [0.51, 0.0, 0.085]\n",
    );
    let run = Isolated::new("inobst");
    let (code, out, err, r) = run.supervisor(
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--scenario",
            "in-obstacle",
            "--maps",
            maps.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    let _ = std::fs::remove_file(&cfg);
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.contains("the goal was not reached"), "{err}");
    let g = &r["goals"][0];
    assert_eq!(g["outcome"], "unreachable", "{}", context(&r));
    assert!(g["reason"].is_string(), "{g}");
    let t = g["for_s"].as_f64().unwrap();
    assert!(t <= 1.0, "reported after {t} s: {g}");
    assert_eq!(r["collisions"], 0, "{r}");
    run.assert_clean();
}

#[test]
fn a_map_file_of_another_cell_is_refused_in_one_line_unless_allowed() {
    let maps = crate::shared_map_file();
    let other = repo().join("config/cells/turned-obstacle.toml");
    let run = Isolated::new("othercell");
    let args = [
        "--config",
        other.to_str().unwrap(),
        "--scenario",
        "idle",
        "--duration-s",
        "1",
        "--maps",
        maps.to_str().unwrap(),
    ];
    let (code, out, err, _) = run.supervisor(&args, Duration::from_secs(60));
    assert_eq!(code, 2, "{out}{err}");
    let line: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(line.len(), 1, "{err}");
    assert!(
        line[0].contains("[obstacles]") && !line[0].contains("[arm]"),
        "{err}"
    );
    let mut allowed = args.to_vec();
    allowed.push("--allow-other-cell");
    let (code, out, err, _) = run.supervisor(&allowed, Duration::from_secs(60));
    assert_eq!(code, 0, "{out}{err}");
    run.assert_clean();
}

#[test]
fn the_maps_learn_online_through_the_group() {
    // 1,000 targets from scratch at 2 kHz: targets shown by the supervisor,
    // moves measured in the images, maps saved and evaluated. Offline, the
    // same 1,000 targets give 4.7 px; online gave 6.7-7.7 px (910 px while
    // moves were measured before the tracker had found the marker again).
    // The full run's figures are in the README.
    let run = Isolated::exclusive("learn");
    let save = run.root.with_extension("learned.vmmap");
    let (code, out, err, r) = run.supervisor(
        &[
            "--scenario",
            "learn",
            "--learn-targets",
            "1000",
            "--period-us",
            "500",
            "--learn-save",
            save.to_str().unwrap(),
            "--timeout-s",
            "150",
        ],
        Duration::from_secs(240),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(r["ended"], "learned", "{}", context(&r));
    let file = vm_mapfile::MapFile::load(&save).expect("the learned maps are saved");
    assert_eq!(file.training_targets, 1000);
    assert_eq!(file.database.len(), 1000);
    let l = &r["learned"];
    eprintln!(
        "online, 1000 targets: mean {} px, after feedback {} px, agreement {} deg; {} colliding ticks while learning",
        l["mean_error_px"], l["mean_error_px_feedback"], l["map_agreement_median_deg"], r["collisions"]
    );
    let mean = l["mean_error_px"].as_f64().unwrap();
    // 6.6-8.5 px seen under SCHED_FIFO; without it, beside a CPU hog, the
    // learner sees fewer frames in time. The error after feedback is not
    // bounded: at 1,000 targets a few test targets end far off (1.9-4.9 px
    // mean seen, up to 148 px on one target).
    let mean_px = if realtime(&r) { 12.0 } else { 15.0 };
    assert!(mean <= mean_px, "mean error {mean} px: {l}");
    // At 1,000 targets the maps still collide on a few test targets (2 of
    // 80 seen); the full 15,000 give 0 (README).
    let per_1000 = r["learn_collisions_per_1000_targets"].as_f64().unwrap();
    let ticks = r["collisions"].as_f64().unwrap();
    assert!(
        (per_1000 - ticks).abs() < 1e-9,
        "1,000 targets: {per_1000} vs {ticks}"
    );
    assert_no_restarts(&r);
    let _ = std::fs::remove_file(&save);
    run.assert_clean();
}

/// Starts `supervisor run --scenario idle` in the background; returns the
/// child once all six members run.
fn start_idle(run: &Isolated, maps: &Path, seconds: &str) -> std::process::Child {
    let child = run
        .supervisor_command(&[
            "--scenario",
            "idle",
            "--duration-s",
            seconds,
            "--maps",
            maps.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while run.leftover_processes().len() < 6 {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "the group did not come up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // All six have registered; give them a moment to report ready.
    std::thread::sleep(Duration::from_millis(500));
    child
}

#[test]
fn no_member_outlives_a_killed_supervisor() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("orphans");
    let mut sup = start_idle(&run, &maps, "60");
    sup.kill().unwrap(); // SIGKILL: no clean-up code runs
    sup.wait().unwrap();
    let t = Instant::now();
    while !run.leftover_processes().is_empty() {
        assert!(
            t.elapsed() < Duration::from_secs(1),
            "members outlived the supervisor by 1 s: {:?}",
            run.leftover_processes()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // The next start is not stopped by what the killed run left: its lock
    // file is still there, but the kernel released the lock with the process.
    assert!(
        run.lock_path().exists(),
        "a killed supervisor cannot remove it"
    );
    let t = Instant::now();
    let (code, out, err, r) = run.supervisor(
        &[
            "--scenario",
            "idle",
            "--duration-s",
            "0.5",
            "--maps",
            maps.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(!err.contains("another group"), "{err}");
    assert!(r["cycles"].as_u64().unwrap() > 300);
    // Start-up, 0.5 s of running and the stop; generous for a debug build.
    assert!(t.elapsed() < Duration::from_secs(20), "{:?}", t.elapsed());
    run.assert_clean();
}

#[test]
fn a_hung_member_is_detected_by_its_heartbeat_and_restarted() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("hang");
    let sup = start_idle(&run, &maps, "3");
    // The tracker: the process whose environment carries the prefix and
    // whose command line names it.
    let pid = run
        .leftover_processes()
        .into_iter()
        .find(|p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .map(|c| String::from_utf8_lossy(&c).contains("tracker"))
                .unwrap_or(false)
        })
        .expect("a tracker process");
    // SAFETY: plain syscall.
    unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
    let r = run.report_of(sup);
    let events = r["events"].as_array().unwrap();
    let hung = events
        .iter()
        .find(|e| e["process"] == "tracker" && e["what"] == "hung")
        .unwrap_or_else(|| panic!("no hang detected: {events:?}"));
    // "silent for S ms, killed; the watch's pass before was G ms earlier"
    let words: Vec<&str> = hung["detail"]
        .as_str()
        .unwrap()
        .split_whitespace()
        .collect();
    let silent_ms: f64 = words[2].parse().unwrap();
    let gap_ms: f64 = words[words.len() - 3].parse().unwrap();
    // At the deadline, within a few passes of the watch (2 ms apart) after
    // the pass before the verdict, which a machine that holds the
    // supervisor up (for less than a stall, half the deadline) makes late:
    // once in a soak run beside a CPU hog the verdict came 118 ms past the
    // deadline, the members' own longest gaps 33 ms.
    let deadline = r["heartbeat_deadline_ms"].as_f64().unwrap();
    assert!(
        silent_ms >= deadline && silent_ms <= deadline + gap_ms + 50.0,
        "detected after {silent_ms} ms of silence: {}",
        context(&r)
    );
    assert_eq!(r["restarts"]["tracker"], 1, "{events:?}");
    assert_eq!(r["collisions"], 0);
    run.assert_clean();
}

/// The newest `JointState` on `states`, if one came.
fn newest_state(states: &vm_ipc::Sub<vm_msgs::JointState>) -> Option<vm_msgs::JointState> {
    let mut last = None;
    while let Ok(Some(s)) = states.receive() {
        last = Some(*s.payload());
    }
    last
}

/// The first `JointState` of a live group (its header carries the run id).
fn first_state(states: &vm_ipc::Sub<vm_msgs::JointState>) -> vm_msgs::JointState {
    let t = Instant::now();
    loop {
        if let Some(js) = newest_state(states) {
            return js;
        }
        assert!(t.elapsed() < Duration::from_secs(10), "no joint state");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// The pid of a running supervisor for this run (the one whose lock it is).
fn holder_pid(run: &Isolated) -> u32 {
    let text = std::fs::read_to_string(run.lock_path()).expect("the lock names its holder");
    text.split_whitespace()
        .nth(1)
        .and_then(|p| p.trim_end_matches(',').parse().ok())
        .unwrap_or_else(|| panic!("no pid in {text:?}"))
}

#[test]
fn a_second_supervisor_on_a_live_prefix_is_refused_and_the_first_run_is_untouched() {
    // Two terminals on one machine: `run --scenario idle`, then a second
    // `run --scenario two-map` on the same prefix. Before the run lock the
    // two groups joined each other's services and the first arm was driven
    // into the pillar (17 collisions).
    let maps = crate::shared_map_file();
    let run = Isolated::new("twice");
    let t_first = Instant::now();
    let first = start_idle(&run, &maps, "4");
    let pid = holder_pid(&run);
    assert_eq!(pid, first.id());
    let t = Instant::now();
    let (code, out, err, _) = run.supervisor(
        &["--scenario", "two-map", "--maps", maps.to_str().unwrap()],
        Duration::from_secs(30),
    );
    let refused_after = t.elapsed();
    assert_eq!(code, 2, "{out}{err}");
    assert!(
        refused_after < Duration::from_secs(1),
        "refused only after {refused_after:?}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    for want in [
        "another group runs".to_string(),
        format!("pid {pid}"),
        "scenario idle".to_string(),
        "started 20".to_string(),
        "--ipc-prefix".to_string(),
    ] {
        assert!(err.contains(&want), "{want:?} not in: {err}");
    }
    let r = run.report_of(first);
    let ran_ms = t_first.elapsed().as_millis() as u64;
    assert_eq!(r["ended"], "duration elapsed", "{r}");
    assert_eq!(r["collisions"], 0, "{r}");
    assert_no_restarts(&r);
    // One servo at 1 kHz cannot report more cycles than the milliseconds
    // its supervisor ran; a second servo on the services would double it.
    let cycles = r["cycles"].as_u64().unwrap();
    let wall_ms = (r["wall_s"].as_f64().unwrap() * 1e3) as u64;
    assert!(cycles <= ran_ms, "{cycles} cycles in {ran_ms} ms");
    // Only that the group ran: on a loaded machine the servo skips the
    // periods it lost (3,976 cycles in 4,450 ms were seen beside two builds).
    assert!(cycles >= wall_ms / 2, "{cycles} cycles in {wall_ms} ms");
    for (p, d) in r["dropped_messages"].as_object().unwrap() {
        assert_eq!(d["other_run"], 0, "{p}: {d}");
    }
    run.assert_clean();
}

#[test]
fn a_stray_publisher_cannot_move_the_arm_and_is_counted() {
    use vm_msgs::{service, Header, JointCommand, JointState, RunId, Sender, PROTOCOL_VERSION};
    let maps = crate::shared_map_file();
    let run = Isolated::new("stray");
    let sup = start_idle(&run, &maps, "4");
    // This test process is the stray: same user, same prefix and root.
    let ipc = vm_ipc::Ipc::with_config("stray", &run.ipc_config()).unwrap();
    let states = ipc.subscriber::<JointState>(service::JOINT_STATE).unwrap();
    let commands = ipc
        .publisher::<JointCommand>(service::JOINT_COMMAND)
        .unwrap();
    let wake = ipc.notifier(service::event::JOINT_COMMAND).unwrap();
    let newest = || newest_state(&states);
    let first = first_state(&states);
    // The run id is no secret: it is in every message.
    let run_id = RunId(first.header.run_id);
    let n = first.n_joints as usize;
    let pose0 = first.joint_rad;
    let mut moved = 0.0f64;
    let mut sent = 0u32;
    let t = Instant::now();
    let mut k = 0usize;
    while t.elapsed() < Duration::from_millis(1500) {
        let Some(js) = newest() else {
            std::thread::sleep(Duration::from_micros(200));
            continue;
        };
        let drift = js.joint_rad[..n].iter().zip(&pose0[..n]);
        moved = drift.fold(moved, |m, (a, b)| m.max((a - b).abs()));
        // Five kinds, in a rotating order so that each is the newest in
        // the servo's buffer now and then. All but the NaN one ask for a
        // real move of 0.3 rad per joint.
        for i in 0..5 {
            let mut c = JointCommand::zeroed(run_id);
            c.n_joints = n as u32;
            for j in 0..n {
                c.joint_rad[j] = js.joint_rad[j] + 0.3;
            }
            c.map = 1;
            match (k + i) % 5 {
                0 => c.header = Header::new(RunId(run_id.0 ^ 0x5a5a), Sender::Controller, 0, 0),
                1 => c.joint_rad[1] = f64::NAN,
                2 => c.map = 7,
                3 => c.header = Header::new(run_id, Sender::Camera1, 0, 0),
                _ => c.header.protocol = PROTOCOL_VERSION + 7,
            }
            c.header.seq = js.header.seq;
            c.header.stamp_ns = vm_ipc::now_ns();
            if vm_ipc::send(&commands, c) {
                sent += 1;
            }
            let _ = wake.notify();
        }
        k += 1;
        std::thread::sleep(Duration::from_micros(300));
    }
    drop((states, commands, wake, ipc));
    let r = run.report_of(sup);
    assert!(sent > 1000, "only {sent} stray commands sent");
    assert!(
        moved < 1e-9,
        "the arm moved {moved} rad under stray commands"
    );
    assert_eq!(r["collisions"], 0, "{r}");
    assert_no_restarts(&r);
    let d = &r["dropped_messages"]["servo"];
    eprintln!(
        "stray: {sent} commands sent; the servo dropped {d}, refused {} ticks; largest motion {moved} rad",
        r["rejected_commands"]
    );
    for field in ["other_run", "wrong_sender", "malformed"] {
        assert!(
            d[field].as_u64().unwrap() > 0,
            "servo dropped no {field}: {d}"
        );
    }
    run.assert_clean();
}

/// A message of type `T` with random bytes. Every message is plain numbers
/// and byte arrays, valid for any bit pattern.
fn random_message<T: Copy>(rng: &mut impl rand::RngCore) -> T {
    let mut v = std::mem::MaybeUninit::<T>::uninit();
    // SAFETY: the bytes are all written before `assume_init`, and every
    // field of the messages is an integer, a float or a byte array.
    unsafe {
        let bytes = std::slice::from_raw_parts_mut(v.as_mut_ptr() as *mut u8, size_of::<T>());
        rng.fill_bytes(bytes);
        v.assume_init()
    }
}

/// Publishes eight random `T`s on `p`: half with a random header (another
/// protocol, another run), half with this run's id, the expected sender and
/// the protocol version, so that they reach each reader's validation.
fn fuzz<T: vm_msgs::Message + HasHeader>(
    p: &vm_ipc::Pub<T>,
    run: vm_msgs::RunId,
    from: vm_msgs::Sender,
    rng: &mut impl rand::RngCore,
) {
    for k in 0..8 {
        let mut m: T = random_message(rng);
        if k % 2 == 0 {
            let h = m.header_mut();
            h.run_id = run.0;
            h.sender = from as u32;
            h.protocol = vm_msgs::PROTOCOL_VERSION;
        }
        vm_ipc::send(p, m);
    }
}

/// Mutable access to a message's header, for the fuzzer.
trait HasHeader {
    fn header_mut(&mut self) -> &mut vm_msgs::Header;
}

macro_rules! has_header {
    ($($t:ty),*) => {$(
        impl HasHeader for $t {
            fn header_mut(&mut self) -> &mut vm_msgs::Header {
                &mut self.header
            }
        }
    )*};
}

has_header!(
    vm_msgs::JointState,
    vm_msgs::Observation,
    vm_msgs::JointCommand,
    vm_msgs::SceneGoal,
    vm_msgs::Heartbeat,
    vm_msgs::ControllerStatus,
    vm_msgs::CycleReport,
    vm_msgs::TrackerReport
);

#[test]
fn every_reader_drops_random_and_malformed_messages_without_a_panic() {
    use rand::SeedableRng;
    use vm_msgs::{service, JointState, RunId, Sender};
    let maps = crate::shared_map_file();
    let run = Isolated::new("fuzz");
    let sup = start_idle(&run, &maps, "6");
    let ipc = vm_ipc::Ipc::with_config("fuzzer", &run.ipc_config()).unwrap();
    let states = ipc.subscriber::<JointState>(service::JOINT_STATE).unwrap();
    let first = first_state(&states);
    let run_id = RunId(first.header.run_id);
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
    let wakes = [
        service::event::JOINT_STATE,
        service::event::CAMERA_FRAME,
        service::event::OBSERVATION,
        service::event::JOINT_COMMAND,
    ]
    .map(|e| ipc.notifier(e).unwrap());
    let frames: Vec<_> = (0..3)
        .map(|c| {
            ipc.publisher::<vm_msgs::CameraFrame>(service::CAMERA_FRAME[c])
                .unwrap()
        })
        .collect();
    let p = (
        ipc.publisher::<JointState>(service::JOINT_STATE).unwrap(),
        ipc.publisher::<vm_msgs::Observation>(service::OBSERVATION)
            .unwrap(),
        ipc.publisher::<vm_msgs::JointCommand>(service::JOINT_COMMAND)
            .unwrap(),
        ipc.publisher::<vm_msgs::SceneGoal>(service::SCENE_GOAL)
            .unwrap(),
        ipc.publisher::<vm_msgs::Heartbeat>(service::HEARTBEAT)
            .unwrap(),
        ipc.publisher::<vm_msgs::ControllerStatus>(service::CONTROLLER_STATUS)
            .unwrap(),
        ipc.publisher::<vm_msgs::CycleReport>(service::CYCLE_REPORT)
            .unwrap(),
        ipc.publisher::<vm_msgs::TrackerReport>(service::TRACKER_REPORT)
            .unwrap(),
        ipc.publisher::<JointState>(service::JOINT_STATE_AHEAD)
            .unwrap(),
    );
    let t = Instant::now();
    let mut rounds = 0;
    while t.elapsed() < Duration::from_millis(1500) {
        fuzz(&p.0, run_id, Sender::Servo, &mut rng);
        fuzz(&p.1, run_id, Sender::Tracker, &mut rng);
        fuzz(&p.2, run_id, Sender::Controller, &mut rng);
        fuzz(&p.3, run_id, Sender::Supervisor, &mut rng);
        fuzz(&p.4, run_id, Sender::Tracker, &mut rng);
        fuzz(&p.5, run_id, Sender::Controller, &mut rng);
        fuzz(&p.6, run_id, Sender::Servo, &mut rng);
        fuzz(&p.7, run_id, Sender::Tracker, &mut rng);
        fuzz(&p.8, run_id, Sender::Servo, &mut rng);
        // Frames: 256 KiB each, written in place into the loaned sample.
        for (c, p) in frames.iter().enumerate() {
            let sample = p.loan_uninit().unwrap();
            // SAFETY: plain numbers and bytes, all written below.
            let mut sample = unsafe { sample.assume_init() };
            let f = sample.payload_mut();
            rand::RngCore::fill_bytes(&mut rng, &mut f.pixels);
            f.header = vm_msgs::Header::new(
                run_id,
                [Sender::Camera1, Sender::Camera2, Sender::Camera3][c],
                0,
                0,
            );
            f.camera = rand::Rng::random_range(&mut rng, 0..5);
            f.width_px = rand::Rng::random_range(&mut rng, 511..514);
            f.height_px = 512;
            f.state_sent_ns = rand::RngCore::next_u64(&mut rng);
            let _ = sample.send();
        }
        for w in &wakes {
            let _ = w.notify();
        }
        rounds += 1;
        std::thread::sleep(Duration::from_millis(2));
    }
    drop((p, frames, wakes));
    // And the cycle goes on: the stages that order cycles by stamp (the
    // cameras, the tracker, the controller) were not held by a forged one
    // (a random stamp is far ahead of the clock). Every camera's frame
    // reaches the tracker and the controller answers.
    let observations = ipc
        .subscriber::<vm_msgs::Observation>(service::OBSERVATION)
        .unwrap();
    let commands = ipc
        .subscriber::<vm_msgs::JointCommand>(service::JOINT_COMMAND)
        .unwrap();
    let (mut fresh, mut answered) = (0, 0);
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(1500) && (fresh < 100 || answered < 100) {
        while let Ok(Some(o)) = observations.receive() {
            let ok = o.header.check_origin(run_id, Sender::Tracker).is_ok();
            fresh += (ok && o.stale == [0; 3]) as u32;
        }
        while let Ok(Some(c)) = commands.receive() {
            answered += c.header.check_origin(run_id, Sender::Controller).is_ok() as u32;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(
        fresh >= 100 && answered >= 100,
        "after the fuzz: {fresh} observations with every camera's frame, {answered} commands"
    );
    drop((observations, commands, states, ipc));
    let r = run.report_of(sup);
    assert!(rounds > 30, "only {rounds} rounds");
    eprintln!("fuzz: {rounds} rounds; dropped {}", r["dropped_messages"]);
    // Nothing panicked: no member exited or was restarted.
    assert_no_restarts(&r);
    assert_eq!(r["collisions"], 0, "{r}");
    let d = &r["dropped_messages"];
    for member in [
        "servo",
        "camera1",
        "camera2",
        "camera3",
        "tracker",
        "controller",
        "supervisor",
    ] {
        // A random header fails the protocol check first (malformed); the
        // stray test covers other runs.
        let m = &d[member];
        assert!(m["malformed"].as_u64().unwrap() > 0, "{member}: {m}");
    }
    run.assert_clean();
}
