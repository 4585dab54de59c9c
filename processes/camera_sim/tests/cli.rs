//! `camera_sim` on bad input: one line on stderr naming the problem, exit code 2;
//! `--help` explains itself. The shared tests are in `processes/cli_common.rs`.

const BIN: &str = env!("CARGO_BIN_EXE_camera_sim");
const NAME: &str = "camera_sim";
const ARGS: &[&str] = &["--camera", "1"];
/// The parts of the config it validates (it reads only those).
const PARTS: &[&str] = &["group", "world"];
const HELP: &[&str] = &["--help"];

include!("../../cli_common.rs");
