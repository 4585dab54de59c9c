//! `zenoh_bridge` on bad input: one line on stderr naming the problem, exit
//! code 2; `--help` explains itself. The shared tests are in
//! `processes/cli_common.rs`.

const BIN: &str = env!("CARGO_BIN_EXE_zenoh_bridge");
const NAME: &str = "zenoh_bridge";
const ARGS: &[&str] = &["--out", "visuomotor/v1/observation"];
/// The parts of the config it validates.
const PARTS: &[&str] = &["group"];
const HELP: &[&str] = &["--help"];

include!("../../cli_common.rs");

#[test]
fn a_service_that_does_not_cross_exits_2_naming_the_ones_that_do() {
    let (code, _, err) = run(&["--out", "visuomotor/v1/camera_frame/1"]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains("visuomotor/v1/observation"), "{err}");
}

#[test]
fn nothing_to_carry_exits_2() {
    let (code, _, err) = run(&[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--out"), "{err}");
}

#[test]
fn a_bad_endpoint_exits_2_naming_it() {
    let (code, _, err) = run(&["--out", "visuomotor/v1/observation", "--listen", "nonsense"]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains("--listen"), "{err}");
}
