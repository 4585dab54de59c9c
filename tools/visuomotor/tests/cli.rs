//! The binary's behaviour on bad input: one line on stderr, exit code 2.

use std::process::Command;

fn visuomotor(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_visuomotor"))
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("vm-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn bad_config_gives_one_line_naming_the_field_and_exit_2() {
    let dir = tmp("cfg");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/default.toml"
    ))
    .unwrap()
    .replacen("d0_m = 0.05", "d0_m = nan", 1);
    let path = dir.join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let (code, _, err) = visuomotor(&[
        "train",
        "--config",
        path.to_str().unwrap(),
        "--targets",
        "10",
        "--out",
        dir.join("m").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("som.d0_m"), "{err}");
}

#[test]
fn missing_and_corrupt_map_files_give_exit_2() {
    let dir = tmp("maps");
    let (code, _, err) = visuomotor(&["eval", "--maps", dir.join("none.vmmap").to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("cannot read map file"), "{err}");
    let junk = dir.join("junk.vmmap");
    std::fs::write(&junk, b"VMMAPS\r\n\x01\x00\x00\x00garbage").unwrap();
    let (code, _, err) = visuomotor(&["eval", "--maps", junk.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn train_then_eval_prints_the_documented_json_fields() {
    let dir = tmp("roundtrip");
    let maps = dir.join("m.vmmap");
    let (code, out, err) = visuomotor(&[
        "train",
        "--targets",
        "400",
        "--seed",
        "5",
        "--json",
        "--out",
        maps.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.trim().starts_with('{') && out.contains("\"curve\""),
        "{out}"
    );
    let (code, out, err) = visuomotor(&[
        "eval",
        "--maps",
        maps.to_str().unwrap(),
        "--targets",
        "20",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    for field in [
        "targets",
        "mean_error_px",
        "median_error_px",
        "p95_error_px",
        "max_error_px",
        "mean_error_px_feedback",
        "colliding_poses",
        "min_clearance_m",
        "map_agreement_median_deg",
        "map1_targets",
        "map2_targets",
        "workspace_extent_px",
        "mean_error_pct_of_workspace",
    ] {
        assert!(
            out.contains(&format!("\"{field}\"")),
            "missing {field}: {out}"
        );
    }
}

#[test]
fn unknown_scenario_is_named_with_exit_2() {
    let dir = tmp("plan");
    let maps = dir.join("m.vmmap");
    let (code, _, err) = visuomotor(&[
        "train",
        "--targets",
        "300",
        "--out",
        maps.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = visuomotor(&[
        "plan",
        "--maps",
        maps.to_str().unwrap(),
        "--scenario",
        "nowhere",
    ]);
    assert_eq!(code, 2);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("nowhere") && err.contains("two-map"), "{err}");
}

#[test]
fn train_refuses_an_unwritable_out_before_training() {
    // /proc/version is a file, so nothing can be made under it. The check
    // comes before the 15,000 targets (seconds of work), not after them.
    let t0 = std::time::Instant::now();
    let (code, out, err) = visuomotor(&["train", "--out", "/proc/version/maps.vmmap"]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("--out") && err.contains("/proc/version/maps.vmmap"),
        "{err}"
    );
    assert!(!out.contains("trained"), "{out}");
    assert!(t0.elapsed().as_secs() < 60, "took {:?}", t0.elapsed());
}
