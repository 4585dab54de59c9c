//! The recorder (`supervisor run --record`): started once the group is up,
//! stopped before it, never restarted. It is not a member: no member waits
//! for it, its silence is no fault, and when it dies the run goes on and
//! the report says when. What it kept and lost comes from the stats file it
//! rewrites every second.

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

/// What to record.
#[derive(Clone, Debug)]
pub struct RecordOptions {
    /// The MCAP file.
    pub out: PathBuf,
    /// Frames every this many cycles (`None`: the config's
    /// `group.record_frame_every`).
    pub frame_every: Option<u64>,
}

/// The recorder's part of the report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RecordingReport {
    /// The file.
    pub file: String,
    /// The recorder's own counts (its stats file), if it wrote any.
    pub stats: Option<serde_json::Value>,
    /// When it exited before the end of the run, s after the group was up,
    /// and how.
    pub died: Option<(f64, String)>,
    /// A kill injected with `--inject kill:recorder@…`, s.
    pub killed_at_s: Option<f64>,
}

/// The running recorder.
pub struct Recorder {
    child: Option<Child>,
    file: PathBuf,
    stats: PathBuf,
    t0: Instant,
    died: Option<(f64, String)>,
    kill_at_s: Option<f64>,
    killed_at_s: Option<f64>,
}

impl Recorder {
    /// Starts `recorder` from `bin_dir` with the members' environment.
    pub fn start(
        bin_dir: &Path,
        env: &[(String, String)],
        config: &Path,
        maps: Option<&Path>,
        opts: &RecordOptions,
        meta: &[(String, String)],
        kill_at_s: Option<f64>,
    ) -> anyhow::Result<Self> {
        let stats = opts.out.with_extension("stats.json");
        let _ = std::fs::remove_file(&stats);
        let mut args: Vec<String> = vec![
            "--config".into(),
            config.display().to_string(),
            "--out".into(),
            opts.out.display().to_string(),
            "--stats".into(),
            stats.display().to_string(),
        ];
        if let Some(m) = maps {
            args.extend(["--maps".into(), m.display().to_string()]);
        }
        if let Some(n) = opts.frame_every {
            args.extend(["--frame-every".into(), n.to_string()]);
        }
        for (k, v) in meta {
            args.extend(["--meta".into(), format!("{k}={v}")]);
        }
        let child = crate::launch::spawn_child(&bin_dir.join("recorder"), &args, env)?;
        Ok(Self {
            child: Some(child),
            file: opts.out.clone(),
            stats,
            t0: Instant::now(),
            died: None,
            kill_at_s,
            killed_at_s: None,
        })
    }

    /// The group is up: injected times count from now.
    pub fn group_up(&mut self) {
        self.t0 = Instant::now();
    }

    /// Whether its subscribers are open (it has written its stats file).
    pub fn ready(&self) -> bool {
        self.stats.exists()
    }

    /// How it exited, if it has.
    pub fn died(&self) -> Option<&str> {
        self.died.as_ref().map(|d| d.1.as_str())
    }

    /// Notices an exit, and carries out an injected kill when due.
    pub fn watch(&mut self) {
        let t = self.t0.elapsed().as_secs_f64();
        let Some(child) = self.child.as_mut() else {
            return;
        };
        if let (Some(at), None) = (self.kill_at_s, self.killed_at_s) {
            if t >= at {
                // SAFETY: plain syscall.
                unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
                self.killed_at_s = Some(t);
                tracing::info!("injected: recorder killed at {t:.2} s");
            }
        }
        if let Ok(Some(status)) = child.try_wait() {
            tracing::warn!("the recorder exited at {t:.2} s ({status}); the run goes on");
            self.died = Some((t, status.to_string()));
            self.child = None;
        }
    }

    /// Stops it (SIGTERM, then SIGKILL after `grace`) and reads its counts.
    pub fn stop(mut self, grace: Duration) -> RecordingReport {
        if let Some(mut child) = self.child.take() {
            crate::launch::stop_child(&mut child, grace);
        }
        let stats = std::fs::read_to_string(&self.stats)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        RecordingReport {
            file: self.file.display().to_string(),
            stats,
            died: self.died,
            killed_at_s: self.killed_at_s,
        }
    }
}
