//! [internal] The configuration file: `config/*.toml` read into `Raw` serde
//! structs that reject unknown keys ([`raw`]), the range checks every part
//! shares ([`check`]), and the process group's settings ([`GroupConfig`]).
//!
//! Config is parsed at the edge. This crate owns the file, not its parts:
//! each crate validates the part it owns into its own typed spec (the
//! world's with `vm-world`, the maps' with `vm-som`, the planner's and the
//! controller's with `vm-control`). A process reads the [`Document`] and
//! validates only the parts it uses, so the controller never holds the
//! arm's geometry or the cameras' poses. This crate depends on nothing a
//! controller must not link.
//!
//! Every number is range-checked so that NaN fails, and every error names the
//! field, what was expected and what was found:
//!
//! ```
//! let err = vm_config::Document::from_toml_str("[arm]\nbogus = 1\n", "inline").unwrap_err();
//! assert!(err.to_string().contains("bogus"), "{err}");
//! ```
#![deny(missing_docs)]

pub mod check;
mod group;
mod hosts;
#[allow(missing_docs)] // the fields are the file's keys, documented there
pub mod raw;

pub use group::{CycleCpu, GroupConfig, Thresholds};
pub use hosts::{HostsConfig, MEMBER_NAMES};
use raw::RawConfig;

/// Why a configuration could not be loaded.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's reason.
        message: String,
    },
    /// The text is not valid TOML for the schema (syntax, wrong type, unknown
    /// or missing key).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// What the TOML reader said, on one line.
        message: String,
    },
    /// A value is out of range or inconsistent with another.
    #[error("{path}: {field}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// Dotted path of the offending field, e.g. `arm.joints[1].limits_deg`.
        field: String,
        /// What was expected and what was found.
        message: String,
    },
}

/// The parsed file: every key known and of the right type, nothing yet
/// range-checked. Each part is validated by its owner through
/// [`Document::section`].
#[derive(Clone, Debug)]
pub struct Document {
    raw: RawConfig,
    origin: String,
}

impl Document {
    /// Reads and parses a config file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses config text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let raw: RawConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            message: one_line(&e.to_string()),
        })?;
        Ok(Self {
            raw,
            origin: origin.to_string(),
        })
    }

    /// The file's values as written.
    pub fn raw(&self) -> &RawConfig {
        &self.raw
    }

    /// The file (or text) it came from.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Validates one part with `validate`, naming this file in the error.
    pub fn section<T>(
        &self,
        validate: impl FnOnce(&RawConfig) -> check::VResult<T>,
    ) -> Result<T, ConfigError> {
        validate(&self.raw).map_err(|(field, message)| ConfigError::Invalid {
            path: self.origin.clone(),
            field,
            message,
        })
    }

    /// The number of joints: the one fact about the arm that the learner and
    /// the controller may know.
    pub fn n_joints(&self) -> Result<usize, ConfigError> {
        self.section(|r| {
            let n = r.arm.joints.len();
            if n == 0 || n > vm_cell::MAX_JOINTS {
                return check::err(
                    "arm.joints",
                    format!("needs 1 to {} joints, got {n}", vm_cell::MAX_JOINTS),
                );
            }
            Ok(n)
        })
    }

    /// The two-host split (`[hosts]`; its defaults when absent).
    pub fn hosts(&self) -> Result<HostsConfig, ConfigError> {
        self.section(|r| HostsConfig::validate(&r.hosts))
    }

    /// The process group's settings.
    pub fn group(&self) -> Result<GroupConfig, ConfigError> {
        self.section(|r| GroupConfig::validate(&r.group))
    }
}

/// The sections of the config a map file is trained for: what the maps
/// learned (the arm, the cameras, the obstacles, the workspace) and how
/// (the maps' own settings, the training run).
pub const CELL_SECTIONS: [&str; 6] = [
    "arm",
    "cameras",
    "obstacles",
    "workspace",
    "som",
    "training",
];

/// A stable 64-bit hash of each of [`CELL_SECTIONS`]' values, as parsed
/// (so comments, order and spacing in the file do not count; a changed
/// number does). A map file records the fingerprint it was trained under.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct CellFingerprint(pub [u64; 6]);

impl CellFingerprint {
    /// The fingerprint of a parsed file.
    pub fn of(raw: &RawConfig) -> Self {
        // FNV-1a over each section's `Debug` text: field names and values
        // (f64 printed exactly, shortest round trip), nothing else.
        fn fnv(text: &str) -> u64 {
            text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
                (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
            })
        }
        Self([
            fnv(&format!("{:?}", raw.arm)),
            fnv(&format!("{:?}", raw.cameras)),
            fnv(&format!("{:?}", raw.obstacles)),
            fnv(&format!("{:?}", raw.workspace)),
            fnv(&format!("{:?}", raw.som)),
            fnv(&format!("{:?}", raw.training)),
        ])
    }

    /// The sections in which `other` differs from this one.
    pub fn differs(&self, other: &Self) -> Vec<&'static str> {
        (0..CELL_SECTIONS.len())
            .filter(|&i| self.0[i] != other.0[i])
            .map(|i| CELL_SECTIONS[i])
            .collect()
    }
}

impl Document {
    /// The fingerprint of this file's cell ([`CellFingerprint`]).
    pub fn cell_fingerprint(&self) -> CellFingerprint {
        CellFingerprint::of(&self.raw)
    }
}

/// Folds the TOML reader's multi-line message (with its source excerpt) into
/// one line.
fn one_line(s: &str) -> String {
    let mut parts: Vec<&str> = s
        .lines()
        .map(str::trim)
        .filter(|l| {
            !l.is_empty() && !l.starts_with('|') && !l.chars().all(|c| c == '^' || c == ' ')
        })
        .collect();
    parts.dedup();
    parts.join(": ")
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEFAULT: &str = include_str!("../../../config/default.toml");

    fn with(old: &str, new: &str) -> String {
        assert!(DEFAULT.contains(old), "default config lacks {old:?}");
        DEFAULT.replacen(old, new, 1)
    }

    fn group_field(text: &str) -> String {
        let doc = Document::from_toml_str(text, "t.toml").unwrap();
        match doc.group().unwrap_err() {
            ConfigError::Invalid { field, .. } => field,
            other => panic!("expected a validation error, got {other}"),
        }
    }

    fn hosts_error(text: &str) -> (String, String) {
        let doc = Document::from_toml_str(text, "t.toml").unwrap();
        match doc.hosts().unwrap_err() {
            ConfigError::Invalid { field, message, .. } => (field, message),
            other => panic!("expected a validation error, got {other}"),
        }
    }

    #[test]
    fn the_hosts_split_is_checked() {
        let doc = Document::from_toml_str(DEFAULT, "default.toml").unwrap();
        let h = doc.hosts().unwrap();
        assert_eq!(h.control, ["controller"]);
        assert_eq!(h.cell.len(), 5);
        // Without the section: the same split.
        let cut = DEFAULT.split("\n[hosts]").next().unwrap();
        let d = Document::from_toml_str(cut, "t.toml")
            .unwrap()
            .hosts()
            .unwrap();
        assert_eq!((d.cell, d.control), (h.cell.clone(), h.control.clone()));
        let moved = with(
            "control = [\"controller\"]",
            "control = [\"controller\", \"tracker\"]",
        );
        assert_eq!(hosts_error(&moved).0, "hosts");
        let moved = with(
            "cell = [\"servo\", \"camera1\", \"camera2\", \"camera3\", \"tracker\"]",
            "cell = [\"servo\", \"camera1\", \"camera2\", \"camera3\", \"controller\"]",
        );
        let moved = moved.replacen("control = [\"controller\"]", "control = [\"tracker\"]", 1);
        let (field, why) = hosts_error(&moved);
        assert_eq!(field, "hosts.control");
        assert!(why.contains("frames never cross"), "{why}");
        let typo = with("control = [\"controller\"]", "control = [\"contoller\"]");
        assert!(hosts_error(&typo).1.contains("no member"));
        let bad = with("connect = \"tcp/127.0.0.1:7447\"", "connect = \"7447\"");
        assert_eq!(hosts_error(&bad).0, "hosts.connect");
    }

    #[test]
    fn group_values_are_checked() {
        let zero = with("period_us = 1000", "period_us = 0");
        assert_eq!(group_field(&zero), "group.period_us");
        let late = with("frame_deadline_ratio = 0.6", "frame_deadline_ratio = 1.0");
        assert_eq!(group_field(&late), "group.frame_deadline_ratio");
        let huge = with("goal_settle_cycles = 15", "goal_settle_cycles = 1000000");
        assert_eq!(group_field(&huge), "group.goal_settle_cycles");
        let doc = Document::from_toml_str(DEFAULT, "default.toml").unwrap();
        assert_eq!(doc.group().unwrap().period_us, 1000);
        assert_eq!(doc.n_joints().unwrap(), 4);
    }

    #[test]
    fn the_cycle_cpu_is_a_word_or_a_number() {
        let cpu = |v: &str| {
            let text = with("cycle_cpu = \"auto\"", &format!("cycle_cpu = {v}"));
            Document::from_toml_str(&text, "t.toml").unwrap().group()
        };
        assert_eq!(cpu("\"auto\"").unwrap().cycle_cpu, CycleCpu::Auto);
        assert_eq!(cpu("\"off\"").unwrap().cycle_cpu, CycleCpu::Off);
        assert_eq!(cpu("1").unwrap().cycle_cpu, CycleCpu::Cpu(1));
        for bad in ["-1", "5000", "\"last\""] {
            let e = cpu(bad).unwrap_err().to_string();
            assert!(e.contains("group.cycle_cpu"), "{bad}: {e}");
        }
    }

    #[test]
    fn unknown_key_is_named_on_one_line() {
        let e = Document::from_toml_str(&with("[training]", "[training]\nbogus_key = 3"), "t.toml")
            .unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("bogus_key") && !msg.contains('\n'), "{msg}");
    }

    #[test]
    fn wrong_type_is_a_parse_error() {
        let e = Document::from_toml_str(&with("neurons = 240", "neurons = \"many\""), "t.toml")
            .unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
    }

    #[test]
    fn missing_file_is_an_io_error() {
        assert!(matches!(
            Document::load("/nonexistent/x.toml").unwrap_err(),
            ConfigError::Io { .. }
        ));
    }
}
