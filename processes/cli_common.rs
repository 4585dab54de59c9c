// The bad-input tests every process binary shares. Each process crate's
// `tests/cli.rs` defines `BIN` (its binary), `NAME`, `ARGS` (what the
// binary needs before `--config`) and `HELP` (the arguments that print its
// main help), then `include!`s this file. (Each crate needs a test of its
// own so that `cargo test --workspace` builds its binary for the group
// tests.)

use std::process::Command;

/// Runs the binary as its supervisor would start it (with a run id).
fn run(args: &[&str]) -> (i32, String, String) {
    run_with(args, Some("00000000000000a1"))
}

fn run_with(args: &[&str], run_id: Option<&str>) -> (i32, String, String) {
    let mut cmd = Command::new(BIN);
    cmd.args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .env("VM_IPC_PREFIX", format!("vmcli{}_", std::process::id()))
        .env_remove("VM_RUN_ID");
    if let Some(id) = run_id {
        cmd.env("VM_RUN_ID", id);
    }
    let out = cmd.output().expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn bad_config(name: &str, old: &str, new: &str) -> String {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/default.toml"
    ))
    .unwrap();
    assert!(text.contains(old), "default config lacks {old:?}");
    let dir = std::env::temp_dir().join(format!("vm-cli-{NAME}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text.replacen(old, new, 1)).unwrap();
    path.display().to_string()
}

/// `ARGS` then `extra`.
fn with_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut a: Vec<&str> = ARGS.to_vec();
    a.extend_from_slice(extra);
    a
}

#[test]
fn help_explains_the_process() {
    let (code, out, _) = run(HELP);
    assert_eq!(code, 0);
    assert!(out.contains("--config"), "{out}");
}

#[test]
fn bad_config_values_exit_2_with_one_line_naming_the_field() {
    // A process validates only the parts it reads (`PARTS`), but every
    // process parses the whole file, so an unknown key anywhere is an error.
    for (part, old, new, field) in [
        ("group", "period_us = 1000", "period_us = 0", "group.period_us"),
        ("som", "d0_m = 0.05", "d0_m = nan", "som.d0_m"),
        (
            "world",
            "resolution_px = [512, 512]",
            "resolution_px = [640, 480]",
            "resolution_px",
        ),
        ("file", "[training]", "[training]\nbogus = 1", "bogus"),
    ] {
        if part != "file" && !PARTS.contains(&part) {
            continue;
        }
        let cfg = bad_config("bad.toml", old, new);
        let (code, _, err) = run(&with_args(&["--config", cfg.as_str()]));
        assert_eq!(code, 2, "{field}: {err}");
        assert!(err.contains(field), "{field}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    }
}

#[test]
fn a_missing_config_exits_2() {
    let (code, _, err) = run(&with_args(&["--config", "/nonexistent/cell.toml"]));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/nonexistent/cell.toml"), "{err}");
}

#[test]
fn a_member_started_without_a_supervisor_refuses_to_run_loose() {
    if NAME == "supervisor" {
        return; // the supervisor draws the run id itself
    }
    let (code, _, err) = run_with(&with_args(&[]), None);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains("--standalone") && err.contains("VM_RUN_ID"), "{err}");
    // A run id that is not one is bad input too.
    let (code, _, err) = run_with(&with_args(&[]), Some("not-hex"));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("VM_RUN_ID"), "{err}");
}

#[test]
fn a_bad_command_line_value_exits_2() {
    let (code, _, err) = run(&["--no-such-flag"]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
}
