//! What scopes a run: its environment (prefix, root, run id, period), the
//! run id, and removing what a run leaves behind.

use crate::ports::IceoryxConfig as Config;
use crate::wait::now_ns;
use iceoryx2::prelude::*;
use vm_msgs::RunId;

/// Environment variable with the run id (hex) the supervisor hands every
/// member it starts.
pub const ENV_RUN_ID: &str = "VM_RUN_ID";

/// The run id in `text` (16 hex digits, as [`RunId`] prints).
pub fn parse_run_id(text: &str) -> Result<RunId, String> {
    u64::from_str_radix(text.trim(), 16)
        .map(RunId)
        .map_err(|_| format!("{ENV_RUN_ID}={text:?} is not a run id (hex digits)"))
}

/// A fresh run id for a supervisor: random, never [`RunId::STANDALONE`].
pub fn draw_run_id() -> RunId {
    let mut v = 0u64;
    while v == RunId::STANDALONE.0 {
        let mut b = [0u8; 8];
        // SAFETY: a valid buffer of its length; getrandom fills it or fails.
        let r = unsafe { libc::getrandom(b.as_mut_ptr().cast(), b.len(), 0) };
        v = if r == 8 {
            u64::from_ne_bytes(b)
        } else {
            // No getrandom: the clock and pid still differ between runs.
            now_ns() ^ (u64::from(std::process::id()) << 40)
        };
    }
    RunId(v)
}

/// Removes the resources of every dead node of a run; returns how many
/// nodes were cleaned.
pub fn cleanup_dead_nodes(config: &Config) -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Counts the nodes of a run that are alive.
pub fn alive_nodes(config: &Config) -> usize {
    let mut n = 0;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::<ipc::Service>::Alive(_) = state {
            n += 1;
        }
        CallbackProgression::Continue
    });
    n
}

/// Files in `/dev/shm` that belong to a run with this prefix.
pub fn shm_files(prefix: &str) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(e.path());
            }
        }
    }
    out
}

/// Removes the run's small global management segment once no node of the
/// run is alive (iceoryx2 leaves it for the next node to reuse). Returns
/// whether it was removed.
pub fn remove_global_segment(config: &Config, prefix: &str) -> bool {
    if alive_nodes(config) > 0 {
        return false;
    }
    let mut removed = false;
    for f in shm_files(prefix) {
        if f.to_string_lossy().ends_with(".global_mgmt") {
            removed |= std::fs::remove_file(f).is_ok();
        }
    }
    removed
}

/// Removes every file of a run: its shared memory and its root directory.
pub fn remove_run_files(prefix: &str, root: Option<&str>) {
    for f in shm_files(prefix) {
        let _ = std::fs::remove_file(f);
    }
    if let Some(r) = root {
        let _ = std::fs::remove_dir_all(r);
    }
}

/// Environment variable overriding `group.period_us` for a run.
pub const ENV_PERIOD_US: &str = "VM_PERIOD_US";

/// Environment variable overriding `group.render_ahead` for a run
/// (`true` or `false`).
pub const ENV_RENDER_AHEAD: &str = "VM_RENDER_AHEAD";
