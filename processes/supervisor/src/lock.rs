//! One group per iceoryx2 prefix: the supervisor's exclusive run lock.
//!
//! Two groups on one prefix join each other's services, and a servo then
//! follows commands that were not meant for it. So a supervisor takes an
//! exclusive `flock` before it starts anything, on a file named after the
//! prefix in `/dev/shm`. The prefix alone is the key: iceoryx2 names its
//! shared memory (the data segments and the services' dynamic state) by
//! prefix and service, flat in `/dev/shm`, whatever the root path. So two
//! runs with one prefix collide there even with different roots.
//!
//! The kernel drops the lock when the holder's file descriptor is closed,
//! which includes a `kill -9`, so a killed supervisor never blocks the next
//! run. The descriptor is close-on-exec, so no member inherits it. The
//! holder writes its pid, scenario and start time into the file, so that a
//! second supervisor can say which group runs.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::MetadataExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

/// Where the lock files live (the namespace they guard).
pub const LOCK_DIR: &str = "/dev/shm";

/// Why the lock was not taken.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LockError {
    /// Another supervisor holds it (what it wrote about itself).
    #[error("another group runs on iceoryx2 prefix {prefix:?} ({holder}); to run beside it, give this run its own --ipc-prefix (and --ipc-root)")]
    Busy {
        /// The prefix.
        prefix: String,
        /// The holder's own description: pid, scenario, start time.
        holder: String,
    },
    /// The lock file could not be opened or locked.
    #[error("run lock {path}: {reason}")]
    Io {
        /// The lock file.
        path: String,
        /// The OS's reason.
        reason: String,
    },
}

/// The held lock; released (and its file removed) on drop, or by the kernel
/// when the process dies.
#[derive(Debug)]
pub struct RunLock {
    file: File,
    path: PathBuf,
}

/// The lock file of `prefix` in `dir`. It does not start with the prefix,
/// so the run's own clean-up (which removes the prefix's files) leaves it.
pub fn lock_path(dir: &Path, prefix: &str) -> PathBuf {
    dir.join(format!(".visuomotor-run-{prefix}.lock"))
}

impl RunLock {
    /// Takes the lock of `prefix` in [`LOCK_DIR`] at once or fails;
    /// `about` is what a refused supervisor is told about this run.
    pub fn acquire(prefix: &str, about: &str) -> Result<Self, LockError> {
        Self::acquire_in(Path::new(LOCK_DIR), prefix, about)
    }

    /// [`Self::acquire`] with the lock file in `dir`.
    pub fn acquire_in(dir: &Path, prefix: &str, about: &str) -> Result<Self, LockError> {
        let path = lock_path(dir, prefix);
        let io = |e: std::io::Error| LockError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        };
        // A releasing holder removes the file before it unlocks. One who
        // opened the old file in between may then lock a removed file, so
        // a lock counts only while the path still names the locked file.
        for _ in 0..100 {
            let opened = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path);
            // Another user's file (left by a killed run of theirs): flock
            // works on a read-only descriptor too; then this run cannot
            // write about itself, which only the message of a refused
            // supervisor misses.
            let (mut file, writable) = match opened {
                Ok(f) => (f, true),
                Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
                    (File::open(&path).map_err(io)?, false)
                }
                Err(e) => return Err(io(e)),
            };
            // SAFETY: a valid descriptor owned by `file`.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() != Some(libc::EWOULDBLOCK) {
                    return Err(io(e));
                }
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                return Err(LockError::Busy {
                    prefix: prefix.to_string(),
                    holder: if holder.is_empty() {
                        "it is starting".to_string()
                    } else {
                        holder.replace('\n', " ")
                    },
                });
            }
            let same = match (file.metadata(), std::fs::metadata(&path)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue; // locked a file its holder had just removed
            }
            if writable {
                file.set_len(0).map_err(io)?;
                file.rewind().map_err(io)?;
                file.write_all(about.as_bytes()).map_err(io)?;
            }
            return Ok(Self { file, path });
        }
        Err(io(std::io::Error::other(
            "the lock file kept being replaced",
        )))
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Remove first, then unlock (on close): see `acquire_in`.
        let _ = std::fs::remove_file(&self.path);
        // SAFETY: a valid descriptor owned by `self.file`.
        unsafe { libc::flock(self.file.as_raw_fd(), libc::LOCK_UN) };
    }
}

/// "pid 1234, scenario two-map, started 2026-12-15 07:30:01 UTC": what a
/// supervisor writes about itself into its lock.
pub fn describe_run(scenario: &str) -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    format!(
        "pid {}, scenario {scenario}, started {}",
        std::process::id(),
        utc(now)
    )
}

/// Seconds since the Unix epoch as `YYYY-MM-DD hh:mm:ss UTC`.
fn utc(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let s = secs % 86_400;
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        s / 3600,
        s / 60 % 60,
        s % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("vm-lock-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_second_lock_on_a_prefix_is_refused_naming_the_holder() {
        let d = dir("busy");
        let first = RunLock::acquire_in(&d, "vm_", "pid 1, scenario idle, started x").unwrap();
        let e = RunLock::acquire_in(&d, "vm_", "pid 2").unwrap_err();
        assert_eq!(
            e,
            LockError::Busy {
                prefix: "vm_".into(),
                holder: "pid 1, scenario idle, started x".into()
            }
        );
        let text = e.to_string();
        assert!(
            text.contains("--ipc-prefix") && !text.contains('\n'),
            "{text}"
        );
        // Another prefix is another group.
        let other = RunLock::acquire_in(&d, "vm2_", "pid 3").unwrap();
        drop(first);
        // Released: the next run takes it at once.
        let again = RunLock::acquire_in(&d, "vm_", "pid 4").unwrap();
        assert_eq!(std::fs::read_to_string(again.path()).unwrap(), "pid 4");
        drop((other, again));
        assert!(
            !lock_path(&d, "vm_").exists(),
            "the file goes with the lock"
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn an_unwritable_lock_directory_is_an_error_not_a_busy_group() {
        let e = RunLock::acquire_in(Path::new("/nonexistent/dir"), "vm_", "x").unwrap_err();
        assert!(matches!(e, LockError::Io { .. }), "{e:?}");
    }

    #[test]
    fn start_times_are_utc_dates() {
        assert_eq!(utc(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc(1_781_509_801), "2026-06-15 07:50:01 UTC");
        assert_eq!(utc(951_782_400), "2000-02-29 00:00:00 UTC");
    }
}
