//! Recording, replay and the recorder's faults, through the supervisor
//! binary: a recorded run reads back with its channels and counts, replays
//! bit for bit, a tampered recording is caught, and a killed recorder
//! leaves the loop alone.

use crate::group::{bin_dir, Isolated};
use std::path::Path;
use std::process::Command;
use std::time::Duration;
use vm_msgs::{service, JointCommand, JointState, Observation};
use vm_record::{Recorded, Recording, Writer};

fn replay(file: &Path, run: &Isolated, extra: &[&str]) -> (i32, String) {
    let out = Command::new(bin_dir().join("supervisor"))
        .arg("replay")
        .arg(file)
        .args(["--ipc-prefix", &format!("{}rp", run.prefix)])
        .args(["--ipc-root", run.root.to_str().unwrap()])
        .arg("--quiet")
        .args(extra)
        .output()
        .expect("supervisor replay starts");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

/// A copy of `from` at `to` with the joint command of cycle `k` changed by
/// one unit in the last place of its first joint.
/// `tools/<script> --json file` run with python3, its output parsed; the
/// script must succeed.
fn python_json(script: &str, file: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tools")
        .join(script);
    let out = Command::new("python3")
        .arg(&script)
        .arg("--json")
        .arg(file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}: {}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn tamper(from: &Recording, to: &Path, k: usize) -> u64 {
    let mut md = from.metadata.clone();
    md.remove("clock_offset_ns");
    let mut w = Writer::create(to, md).unwrap();
    macro_rules! copy {
        ($($t:ty),*) => {$(
            for m in from.messages::<$t>().unwrap() {
                w.message(&m).unwrap();
            }
        )*};
    }
    copy!(JointState, Observation);
    let mut cmds = from.messages::<JointCommand>().unwrap();
    let tick = cmds[k].header.seq;
    cmds[k].joint_rad[0] = f64::from_bits(cmds[k].joint_rad[0].to_bits() + 1);
    for c in &cmds {
        w.message(c).unwrap();
    }
    copy!(
        vm_msgs::ControllerStatus,
        vm_msgs::SceneGoal,
        vm_msgs::CycleReport,
        vm_msgs::TrackerReport
    );
    // SAFETY: a frame is numbers and bytes only; all-zero is one.
    let mut frame: Box<vm_msgs::CameraFrame> = unsafe { Box::new(core::mem::zeroed()) };
    for f in from.frames() {
        frame.pixels.copy_from_slice(&f.pixels().unwrap());
        frame.camera = f.camera as u32;
        frame.header.seq = f.seq as u64;
        frame.state_sent_ns = f.state_sent_ns;
        w.frame(&frame).unwrap();
    }
    w.finish().unwrap();
    tick
}

#[test]
fn a_recorded_run_reads_back_replays_bit_for_bit_and_a_changed_command_is_caught() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("rec");
    std::fs::create_dir_all(&run.root).unwrap();
    let file = run.root.join("run.mcap");
    // Every frame, at 50 Hz: the recorder keeps up (a PNG per frame),
    // even a debug build beside other group tests and a busy loop on every
    // core (at 250 Hz one lost 13 % of the frames beside another test; at
    // 100 Hz, with the busy loops, 3 of 1,129).
    let (code, out, err, r) = run.supervisor(
        &[
            "--scenario",
            "two-map",
            "--maps",
            maps.to_str().unwrap(),
            "--record",
            file.to_str().unwrap(),
            "--frame-every",
            "1",
            "--period-us",
            "20000",
        ],
        Duration::from_secs(120),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(r["goal_reached"], true, "{out}");
    let stats = &r["recording"]["stats"];
    assert_eq!(stats["finished"], true, "{}", r["recording"]);
    assert!(stats["write_error"].is_null(), "{stats}");
    for (topic, lost) in stats["lost"].as_object().unwrap() {
        assert_eq!(lost, 0, "the recorder lost {topic} messages: {stats}");
    }

    let rec = Recording::open(&file).unwrap();
    assert!(rec.truncated.is_none(), "{:?}", rec.truncated);
    for k in [
        "config",
        "maps_fnv1a64",
        "clock_offset_ns",
        "run_id",
        "frame_every",
    ] {
        assert!(rec.metadata.contains_key(k), "metadata lacks {k}");
    }
    // The file holds what the recorder counted, a channel per service.
    for (topic, n) in stats["written"].as_object().unwrap() {
        assert_eq!(rec.counts.get(topic).copied(), n.as_u64(), "{topic}");
    }
    // One joint state per tick, every tick from the first to the last.
    let js = rec.messages::<JointState>().unwrap();
    let (first, last) = (js[0].header.seq, js.last().unwrap().header.seq);
    assert_eq!(js.len() as u64, last - first + 1, "ticks {first}..={last}");
    assert!(js.len() > 100, "{} ticks", js.len());
    // A frame per camera per tick from its first (the cameras start one
    // after the other) to the end.
    for c in 1..=3 {
        let seqs: Vec<u64> = rec
            .frames()
            .iter()
            .filter(|f| f.camera == c)
            .map(|f| f.seq as u64)
            .collect();
        let (a, b) = (seqs[0], *seqs.last().unwrap());
        assert_eq!(seqs.len() as u64, b - a + 1, "camera {c}: frames {a}..={b}");
        assert!(
            b + 2 >= last && a < first + 100,
            "camera {c}: frames {a}..={b} of {first}..={last}"
        );
        assert_eq!(rec.counts[service::CAMERA_FRAME[c - 1]], seqs.len() as u64);
    }
    let cmds = rec.counts[JointCommand::TOPIC];
    assert!(cmds > 50, "{cmds} commands");

    // Foxglove's Python reader: the installed one, else the copy in
    // tools/vendor/python (tools/mcap_check.py picks). It decodes every
    // message through its schema. Only a machine without python3 skips it.
    let py = Command::new("python3").arg("--version").output();
    if py.is_ok_and(|o| o.status.success()) {
        let v = python_json("mcap_check.py", &file);
        eprintln!("checked with {}", v["reader"]);
        let channels = v["channels"].as_object().map_or(0, |c| c.len());
        assert_eq!(channels, rec.counts.len(), "{}", v["channels"]);
        assert!(v["first_joint_state"]["seq"].is_u64(), "{}", v);
        for (topic, n) in &rec.counts {
            assert_eq!(
                v["channels"][topic]["messages"].as_u64(),
                Some(*n),
                "{topic}"
            );
        }
        // tools/cycle_tail.py on the same file: every cycle report read,
        // and the segments of a cycle add up to its e2e (they run from the
        // state's send to the command's arrival without a gap).
        let t = python_json("cycle_tail.py", &file);
        let (cycles, incomplete) = (
            t["cycles"].as_u64().unwrap(),
            t["incomplete_cycles"].as_u64().unwrap(),
        );
        assert_eq!(
            Some(cycles + incomplete),
            rec.counts.get(service::CYCLE_REPORT).copied(),
            "{t}"
        );
        assert!(cycles > 50, "{t}");
        let chain = t["chain"].as_array().unwrap();
        assert!(chain.len() >= 7, "{t}");
        for band in ["middle_10pct_us", "slowest_us"] {
            let seg = &t["segments"];
            let sum: f64 = chain
                .iter()
                .map(|k| seg[k.as_str().unwrap()][band].as_f64().unwrap())
                .sum();
            let e2e = seg["e2e"][band].as_f64().unwrap();
            assert!(
                (sum - e2e).abs() < 1e-6 * e2e.max(1.0),
                "{band}: {sum} vs {e2e}"
            );
        }
    } else {
        eprintln!("python3 is not installed: the Rust reader alone checked the file");
    }

    let (code, text) = replay(&file, &run, &["--compare"]);
    assert_eq!(code, 0, "{text}");
    // Every command compared came out as recorded: all of them but the
    // last cycle or two, recorded after a camera's last frame (the
    // recorder stops before the group).
    let (same, compared) = text
        .split(" commands as recorded")
        .next()
        .and_then(|t| t.rsplit(" and ").next())
        .and_then(|t| t.split_once(" of "))
        .map(|(a, b)| (a.parse::<u64>().unwrap(), b.parse::<u64>().unwrap()))
        .unwrap_or_else(|| panic!("no command count in {text}"));
    assert_eq!(same, compared, "{text}");
    assert!(
        compared + 3 >= cmds && compared <= cmds,
        "{compared} of {cmds}: {text}"
    );

    let changed = run.root.join("changed.mcap");
    let k = cmds as usize / 2;
    let tick = tamper(&rec, &changed, k);
    let (code, text) = replay(&changed, &run, &["--compare"]);
    assert_eq!(code, 3, "{text}");
    assert!(
        text.contains(&format!("first command that differs: tick {tick} ")),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&run.root);
    run.assert_clean();
}

#[test]
fn a_killed_recorder_leaves_the_loop_untouched_and_its_file_readable() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("reckill");
    std::fs::create_dir_all(&run.root).unwrap();
    let file = run.root.join("killed.mcap");
    let (code, out, err, r) = run.supervisor(
        &[
            "--scenario",
            "random",
            "--duration-s",
            "3",
            "--maps",
            maps.to_str().unwrap(),
            "--record",
            file.to_str().unwrap(),
            "--inject",
            "kill:recorder@1.5s",
        ],
        Duration::from_secs(120),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(r["goals_reached"].as_u64().unwrap() >= 1, "{out}");
    assert_eq!(r["collisions"], 0);
    crate::group::assert_no_restarts(&r);
    let rec_report = &r["recording"];
    assert!(rec_report["killed_at_s"].is_number(), "{rec_report}");
    assert!(rec_report["died"].is_array(), "{rec_report}");
    // Killed: no summary, and the chunk in progress is lost; what the
    // recorder had counted (at its last flush, once a second) reads back.
    let rec = Recording::open(&file).unwrap();
    assert!(
        rec.truncated.is_some(),
        "a killed recorder's file has no summary"
    );
    let written = rec_report["stats"]["written"].as_object().unwrap();
    assert!(
        written[JointState::TOPIC].as_u64().unwrap() > 500,
        "{written:?}"
    );
    for (topic, n) in written {
        let got = rec.counts.get(topic).copied().unwrap_or(0);
        assert!(
            got >= n.as_u64().unwrap(),
            "{topic}: {got} read back, {n} counted"
        );
    }
    let _ = std::fs::remove_dir_all(&run.root);
    run.assert_clean();
}

/// The default config with the error thresholds `(misses, p99)` and warn
/// thresholds no higher.
fn thresholds_config(dir: &Path, miss: f64, p99: f64) -> std::path::PathBuf {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/default.toml"),
    )
    .unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let l = match line.split_once(" = ").map(|(k, _)| k) {
            Some("warn_miss_ratio") | Some("error_miss_ratio") => {
                format!("{} = {miss}", line.split_once(" = ").unwrap().0)
            }
            Some("warn_p99_ratio") | Some("error_p99_ratio") => {
                format!("{} = {p99}", line.split_once(" = ").unwrap().0)
            }
            _ => line.to_string(),
        };
        out.push_str(&l);
        out.push('\n');
    }
    let path = dir.join(format!("check-{miss}-{p99}.toml"));
    std::fs::write(&path, out).unwrap();
    path
}

#[test]
fn check_fails_a_run_past_an_error_threshold_and_passes_one_within() {
    let maps = crate::shared_map_file();
    let run = Isolated::new("check");
    std::fs::create_dir_all(&run.root).unwrap();
    // A p99 bound of a hundredth of the period: no run keeps it.
    let strict = thresholds_config(&run.root, 1.0, 0.01);
    let args = |cfg: &Path| {
        vec![
            "--config".to_string(),
            cfg.to_str().unwrap().to_string(),
            "--scenario".into(),
            "idle".into(),
            "--duration-s".into(),
            "1.5".into(),
            "--maps".into(),
            maps.to_str().unwrap().to_string(),
            "--check".into(),
        ]
    };
    let a = args(&strict);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let (code, out, err, r) = run.supervisor(&a, Duration::from_secs(60));
    assert_eq!(code, 3, "{out}{err}");
    assert!(err.contains("fails --check: e2e p99"), "{err}");
    let failed = r["check_failed"].as_array().unwrap();
    assert_eq!(failed.len(), 1, "{failed:?}");
    assert!(
        r["seconds_past_warn"].as_u64().unwrap() >= 1,
        "{}",
        r["seconds_past_warn"]
    );
    // The widest bounds the config takes: every run keeps them.
    let lenient = thresholds_config(&run.root, 1.0, 100.0);
    let a = args(&lenient);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let (code, out, err, r) = run.supervisor(&a, Duration::from_secs(60));
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(r["check_failed"].as_array().unwrap().len(), 0);
    let _ = std::fs::remove_dir_all(&run.root);
    run.assert_clean();
}
