//! `[hosts]`: which members run on which of two hosts, and how the hosts'
//! bridges find each other over Zenoh.

use crate::check::{err, VResult};
use crate::raw::RawHosts;

/// The group's members, as `[hosts]` names them.
pub const MEMBER_NAMES: [&str; 6] = [
    "servo",
    "camera1",
    "camera2",
    "camera3",
    "tracker",
    "controller",
];

/// Two hosts: the cell (the servo, the cameras, the tracker; its
/// supervisor leads the run) and the controller's.
#[derive(Clone, Debug, PartialEq)]
pub struct HostsConfig {
    /// Members on the cell host.
    pub cell: Vec<String>,
    /// Members on the control host.
    pub control: Vec<String>,
    /// The Zenoh endpoint the cell's bridge listens on.
    pub listen: String,
    /// The Zenoh endpoint the control host's bridge connects to.
    pub connect: String,
    /// Find the other host by multicast scouting too.
    pub scout: bool,
    /// The servo acts on a command computed from a state at most this old
    /// when the tick's own has not come (a link's delay); older ones it
    /// never acts on, µs.
    pub command_max_age_us: u64,
}

impl HostsConfig {
    /// Checks the split: every member on exactly one host, and only the
    /// controller away from the cell (camera frames never cross, and the
    /// leader reads the servo's and the tracker's reports).
    pub fn validate(r: &RawHosts) -> VResult<Self> {
        for (field, list) in [("hosts.cell", &r.cell), ("hosts.control", &r.control)] {
            if let Some(m) = list.iter().find(|m| !MEMBER_NAMES.contains(&m.as_str())) {
                return err(
                    field,
                    format!("{m:?} is no member; members: {}", MEMBER_NAMES.join(", ")),
                );
            }
        }
        for m in MEMBER_NAMES {
            let on = [&r.cell, &r.control]
                .iter()
                .filter(|l| l.iter().any(|x| x == m))
                .count();
            if on != 1 {
                return err(
                    "hosts",
                    format!(
                        "{m} is on {on} hosts; name each member on exactly one of cell and control"
                    ),
                );
            }
        }
        if r.control != ["controller"] {
            return err(
                "hosts.control",
                "only the controller runs on the control host: camera frames never cross, so \
                 the cameras and the tracker share a host, and the servo's and the tracker's \
                 reports go to the cell host's supervisor",
            );
        }
        for (field, e) in [("hosts.listen", &r.listen), ("hosts.connect", &r.connect)] {
            if e.split_once('/')
                .is_none_or(|(p, a)| p.is_empty() || a.is_empty())
            {
                return err(
                    field,
                    format!("{e:?} is no endpoint: <protocol>/<address>, e.g. tcp/10.0.0.1:7447"),
                );
            }
        }
        if r.command_max_age_us > 1_000_000 {
            return err("hosts.command_max_age_us", "at most 1 s (1000000)");
        }
        Ok(Self {
            cell: r.cell.clone(),
            control: r.control.clone(),
            listen: r.listen.clone(),
            connect: r.connect.clone(),
            scout: r.scout,
            command_max_age_us: r.command_max_age_us,
        })
    }
}
