//! The process group through the supervisor binary: each test has its own
//! iceoryx2 prefix and root, is bounded in time, and checks that nothing is
//! left behind (no process, no shared memory, no live node).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Where cargo put the process binaries (next to this test's `deps/`).
fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
    for b in [
        "supervisor",
        "servo_sim",
        "camera_sim",
        "tracker",
        "som_controller",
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

/// One isolated run of the group.
pub struct Isolated {
    pub prefix: String,
    pub root: PathBuf,
}

impl Isolated {
    pub fn new(tag: &str) -> Self {
        let prefix = format!("vmt{}{tag}_", std::process::id());
        let root = std::env::temp_dir().join(format!("vm-iox-{}-{tag}", std::process::id()));
        Self { prefix, root }
    }

    /// Where `supervisor run` writes this run's report.
    fn report_path(&self) -> PathBuf {
        self.root.with_extension("report.json")
    }

    /// `supervisor run` with `args` on this run's prefix and root, writing
    /// its report to [`Self::report_path`], quiet, without figures.
    pub fn supervisor_command(&self, args: &[&str]) -> Command {
        let mut cmd = Command::new(bin_dir().join("supervisor"));
        cmd.arg("run")
            .args(args)
            .args([
                "--ipc-prefix",
                &self.prefix,
                "--ipc-root",
                self.root.to_str().unwrap(),
            ])
            .args([
                "--report",
                self.report_path().to_str().unwrap(),
                "--quiet",
                "--no-figures",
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
        let t = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if t.elapsed() > limit {
                let _ = child.kill();
                let _ = child.wait();
                panic!("supervisor ran longer than {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let out = child.wait_with_output().unwrap();
        let json = std::fs::read_to_string(&report)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(serde_json::Value::Null);
        let _ = std::fs::remove_file(&report);
        (
            status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
            json,
        )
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

    /// Asserts that the run left nothing behind.
    pub fn assert_clean(&self) {
        let procs = self.leftover_processes();
        assert!(procs.is_empty(), "processes left running: {procs:?}");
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
    assert_eq!(r["period_us"], 1000);
    assert_eq!(r["collisions"], 0);
    for p in [
        "servo",
        "camera1",
        "camera2",
        "camera3",
        "tracker",
        "controller",
    ] {
        assert_eq!(r["restarts"][p], 0, "{p} restarted: {}", r["events"]);
    }
    let e2e = &r["e2e_latency_us"];
    assert!(e2e["count"].as_u64().unwrap() >= cycles * 9 / 10, "{e2e}");
    assert!(
        e2e["p50"].as_f64().unwrap() < 1000.0,
        "e2e p50 beyond the period: {e2e}"
    );
    for hop in [
        "servo_to_camera",
        "camera_to_tracker",
        "tracker_to_controller",
        "controller_to_servo",
    ] {
        assert!(r["hops"][hop]["count"].as_u64().unwrap() > 0, "{hop}");
    }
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
    assert!(r["min_clearance_m"].as_f64().unwrap() > 0.0);
    let err_px = r["final_error_px"].as_f64().unwrap();
    assert!(err_px <= 0.5, "final error {err_px} px");
    assert!(
        r["changeovers"].as_u64().unwrap() >= 1,
        "the maps must hand over: {r}"
    );
    assert!(r["max_joint_jump_deg_at_changeover"].as_f64().unwrap() <= 2.0);
    let t = &r["tracker_error_px"];
    assert!(t["count"].as_u64().unwrap() > 100);
    assert!(t["mean"].as_f64().unwrap() <= 0.05, "tracker error {t}");
    run.assert_clean();
}

#[test]
fn the_maps_learn_online_through_the_group() {
    // A short run from scratch: the loop works end to end (targets shown by
    // the supervisor, moves measured in the images, maps saved and
    // evaluated). The accuracy of a full run is measured by hand (README).
    let run = Isolated::new("learn");
    let save = run.root.with_extension("learned.vmmap");
    let (code, out, err, r) = run.supervisor(
        &[
            "--scenario",
            "learn",
            "--learn-targets",
            "300",
            "--learn-save",
            save.to_str().unwrap(),
            "--timeout-s",
            "120",
        ],
        Duration::from_secs(180),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(r["ended"], "learned", "{r}");
    let file = vm_mapfile::MapFile::load(&save).expect("the learned maps are saved");
    assert_eq!(file.training_targets, 300);
    assert_eq!(file.database.len(), 300);
    let l = &r["learned"];
    assert!(l["mean_error_px"].as_f64().unwrap().is_finite(), "{l}");
    assert_eq!(r["restarts"]["controller"], 0);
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
        .stderr(Stdio::null())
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
    // The next start is not stopped by what the killed run left.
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
    assert!(r["cycles"].as_u64().unwrap() > 300);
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
    let out = sup.wait_with_output().unwrap();
    assert!(out.status.success());
    let report = run.report_path();
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let events = r["events"].as_array().unwrap();
    let hung = events
        .iter()
        .find(|e| e["process"] == "tracker" && e["what"] == "hung")
        .unwrap_or_else(|| panic!("no hang detected: {events:?}"));
    let silent_ms: f64 = hung["detail"]
        .as_str()
        .unwrap()
        .split_whitespace()
        .nth(2)
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        silent_ms <= 50.0,
        "detected after {silent_ms} ms of silence"
    );
    assert_eq!(r["restarts"]["tracker"], 1, "{events:?}");
    assert_eq!(r["collisions"], 0);
    run.assert_clean();
}
