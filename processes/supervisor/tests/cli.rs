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
