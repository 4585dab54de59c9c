//! `recorder` on bad input: one line on stderr naming the problem, exit code 2;
//! `--help` explains itself. The shared tests are in `processes/cli_common.rs`.

const BIN: &str = env!("CARGO_BIN_EXE_recorder");
const NAME: &str = "recorder";
const ARGS: &[&str] = &["--out", "/tmp/vm-cli-recorder-never-written.mcap"];
/// The parts of the config it validates (it reads only `[group]`).
const PARTS: &[&str] = &["group"];
const HELP: &[&str] = &["--help"];

include!("../../cli_common.rs");

#[test]
fn an_output_it_cannot_create_exits_2_naming_it() {
    let (code, _, err) = run(&["--out", "/proc/no-such-dir/run.mcap"]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains("/proc/no-such-dir"), "{err}");
}
