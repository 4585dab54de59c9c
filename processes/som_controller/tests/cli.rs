//! `som_controller` on bad input: one line on stderr naming the problem, exit code 2;
//! `--help` explains itself. The shared tests are in `processes/cli_common.rs`.

const BIN: &str = env!("CARGO_BIN_EXE_som_controller");
const NAME: &str = "som_controller";
const ARGS: &[&str] = &[];
/// The parts of the config it validates (it reads only those).
const PARTS: &[&str] = &["group", "som"];
const HELP: &[&str] = &["--help"];

include!("../../cli_common.rs");

#[test]
fn a_missing_or_corrupt_map_file_exits_2() {
    let (code, _, err) = run(&["--maps", "/nonexistent/maps.vmmap"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/nonexistent/maps.vmmap"), "{err}");
    let dir = std::env::temp_dir().join(format!("vm-cli-ctl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("corrupt.vmmap");
    std::fs::write(&bad, b"VMMAPS\r\n\x01\x00\x00\x00garbage").unwrap();
    let (code, _, err) = run(&["--maps", bad.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("corrupt.vmmap"), "{err}");
}
