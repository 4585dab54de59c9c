//! `supervisor` on bad input: one line on stderr naming the problem, exit code 2;
//! `--help` explains itself. The shared tests are in `processes/cli_common.rs`.

const BIN: &str = env!("CARGO_BIN_EXE_supervisor");
const NAME: &str = "supervisor";
const ARGS: &[&str] = &["run", "--scenario", "two-map"];
/// The parts of the config it validates (it reads only those).
const PARTS: &[&str] = &["group", "som", "world"];
const HELP: &[&str] = &["run", "--help"];

include!("../../cli_common.rs");

#[test]
fn an_unknown_scenario_exits_2_and_lists_the_known_ones() {
    let (code, _, err) = run(&[
        "run",
        "--scenario",
        "nowhere",
        "--maps",
        "/nonexistent/m.vmmap",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nowhere") && err.contains("two-map"), "{err}");
}

#[test]
fn a_bad_duration_exits_2() {
    let (code, _, err) = run(&["run", "--duration-s=-3"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--duration-s"), "{err}");
}

#[test]
fn run_help_names_the_scenario_option() {
    let (code, out, _) = run(HELP);
    assert_eq!(code, 0);
    assert!(out.contains("--scenario"), "{out}");
}

#[test]
fn a_bad_cycle_cpu_exits_2_in_one_line() {
    let (code, _, err) = run(&["run", "--cycle-cpu", "last"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--cycle-cpu") && err.lines().count() == 1,
        "{err}"
    );
    // A CPU this machine does not let it use: refused before anything runs.
    let (code, _, err) = run(&[
        "run",
        "--scenario",
        "idle",
        "--maps",
        "/nonexistent/m.vmmap",
        "--cycle-cpu",
        "1023",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("group.cycle_cpu = 1023") && err.lines().count() == 1,
        "{err}"
    );
}

#[test]
fn a_report_or_figures_path_that_cannot_be_written_exits_2_before_the_run() {
    // Refused in one line before anything starts (no maps are trained, no
    // group is started), not after a run of minutes with nowhere to put
    // what it measured.
    for (flag, path) in [
        ("--report", "/proc/vm-nowhere/r.json"),
        ("--figures", "/proc/vm-nowhere"),
        ("--figures", "Cargo.toml"),
    ] {
        let (code, _, err) = run(&[
            "run",
            "--scenario",
            "idle",
            "--maps",
            "/nonexistent/m.vmmap",
            flag,
            path,
        ]);
        assert_eq!(code, 2, "{flag} {path}: {err}");
        assert!(
            err.contains(flag) && err.contains(path) && err.lines().count() == 1,
            "{err}"
        );
    }
    // An existing report is not touched by the check.
    let dir = std::env::temp_dir().join(format!("vm-cli-report-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let old = dir.join("old.json");
    std::fs::write(&old, "{\"kept\": true}").unwrap();
    let (code, _, _) = run(&[
        "run",
        "--scenario",
        "idle",
        "--maps",
        "/nonexistent/m.vmmap",
        "--report",
        old.to_str().unwrap(),
        "--figures",
        "/proc/vm-nowhere",
    ]);
    assert_eq!(code, 2);
    assert_eq!(std::fs::read_to_string(&old).unwrap(), "{\"kept\": true}");
    let _ = std::fs::remove_dir_all(&dir);
}
