//! `servo_sim` on bad input: one line on stderr naming the problem, exit code 2;
//! `--help` explains itself. The shared tests are in `processes/cli_common.rs`.

const BIN: &str = env!("CARGO_BIN_EXE_servo_sim");
const NAME: &str = "servo_sim";
const ARGS: &[&str] = &[];
/// The parts of the config it validates (it reads only those).
const PARTS: &[&str] = &["group", "world"];
const HELP: &[&str] = &["--help"];

include!("../../cli_common.rs");

#[test]
fn a_bad_start_pose_exits_2() {
    let (code, _, err) = run(&["--start-rad", "0,nan,0,0"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--start-rad"), "{err}");
}
