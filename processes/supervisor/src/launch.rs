//! What each member is started with: its arguments built from typed
//! settings, once per (re)start, so that a restarted servo gets the arm's
//! pose by a field, not by patching an argument list.

use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use vm_msgs::Sender;

/// Starts `program` with `args` and `env` as the supervisor starts what it
/// watches: no stdin, its own process group, killed when the supervisor
/// dies (`vm_ipc::child_pre_exec`).
pub fn spawn_child(
    program: &std::path::Path,
    args: &[String],
    env: &[(String, String)],
) -> anyhow::Result<Child> {
    let mut cmd = Command::new(program);
    cmd.args(args).stdin(Stdio::null());
    for (k, v) in env {
        cmd.env(k, v);
    }
    // SAFETY: child_pre_exec makes only async-signal-safe calls.
    unsafe {
        cmd.pre_exec(|| vm_ipc::child_pre_exec());
    }
    cmd.spawn()
        .map_err(|e| anyhow::anyhow!("starting {}: {e}", program.display()))
}

/// SIGTERM, then SIGKILL if `child` has not exited within `grace`.
pub fn stop_child(child: &mut Child, grace: Duration) {
    // SAFETY: plain syscall.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let until = Instant::now() + grace;
    while Instant::now() < until {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// The `learn` scenario's settings for the servo and the controller.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnLaunch {
    /// Targets to learn from.
    pub targets: usize,
    /// Where the controller writes the learned maps.
    pub save: String,
    /// The learner's seed.
    pub seed: u64,
    /// Start from the maps of `Launch::maps` instead of fresh ones.
    pub from_maps: bool,
    /// The servo's joint speed limit while learning, deg/s.
    pub servo_max_velocity_degps: f64,
}

/// The members' start settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Launch {
    /// The config file every member reads.
    pub config: String,
    /// The map file of the controller.
    pub maps: String,
    /// The arm's pose when the servo starts (or restarts), rad, one per joint.
    pub start_rad: Vec<f64>,
    /// Every stage does no work (the bare hop chain).
    pub bare: bool,
    /// The camera (0-based) the controller plans one-map routes in.
    pub plan_camera: Option<usize>,
    /// Online learning instead of route following.
    pub learn: Option<LearnLaunch>,
    /// The controller takes a map file of another cell.
    pub allow_other_cell: bool,
    /// The servo acts on late commands this young, µs (0: only each tick's
    /// own; the group on two hosts).
    pub command_max_age_us: u64,
    /// The controller plans around obstacle views (it runs away from the
    /// cameras).
    pub views: bool,
    /// The bridge's arguments after `--config` (on two hosts).
    pub bridge: Vec<String>,
}

fn pose_arg(p: &[f64]) -> String {
    p.iter()
        .map(|v| format!("{v:.9}"))
        .collect::<Vec<_>>()
        .join(",")
}

impl Launch {
    /// The command-line arguments of the member that sends as `who`.
    pub fn args(&self, who: Sender) -> Vec<String> {
        let mut a = vec!["--config".to_string(), self.config.clone()];
        match who {
            Sender::Servo => {
                a.extend(["--start-rad".into(), pose_arg(&self.start_rad)]);
                if self.command_max_age_us > 0 {
                    a.extend([
                        "--command-max-age-us".into(),
                        self.command_max_age_us.to_string(),
                    ]);
                }
                if let Some(l) = &self.learn {
                    a.push("--clamp-commands".into());
                    a.extend([
                        "--max-velocity-degps".into(),
                        format!("{}", l.servo_max_velocity_degps),
                    ]);
                }
            }
            Sender::Camera1 | Sender::Camera2 | Sender::Camera3 => {
                let k = who as u32 - Sender::Camera1 as u32 + 1;
                a.extend(["--camera".into(), k.to_string()]);
            }
            Sender::Controller => {
                a.extend(["--maps".into(), self.maps.clone()]);
                if let Some(c) = self.plan_camera {
                    a.extend(["--plan-camera".into(), (c + 1).to_string()]);
                }
                if self.allow_other_cell {
                    a.push("--allow-other-cell".into());
                }
                if self.views {
                    a.push("--views".into());
                }
                if let Some(l) = &self.learn {
                    a.extend(["--learn".into(), l.targets.to_string()]);
                    a.extend(["--save".into(), l.save.clone()]);
                    a.extend(["--seed".into(), l.seed.to_string()]);
                    if l.from_maps {
                        a.push("--learn-from-maps".into());
                    }
                }
            }
            Sender::Bridge => {
                // Carries messages; no stage to make bare.
                a.extend(self.bridge.iter().cloned());
                return a;
            }
            Sender::Tracker | Sender::Supervisor | Sender::Scenario => {}
        }
        if self.bare {
            a.push("--bare".into());
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn launch() -> Launch {
        Launch {
            config: "c.toml".into(),
            maps: "m.vmmap".into(),
            start_rad: vec![0.5, -0.25, 0.0, 1.0],
            bare: false,
            plan_camera: Some(0),
            learn: None,
            allow_other_cell: false,
            command_max_age_us: 0,
            views: false,
            bridge: vec![],
        }
    }

    #[test]
    fn each_member_gets_its_own_arguments() {
        let l = launch();
        assert_eq!(
            l.args(Sender::Servo),
            [
                "--config",
                "c.toml",
                "--start-rad",
                "0.500000000,-0.250000000,0.000000000,1.000000000"
            ]
        );
        assert_eq!(
            l.args(Sender::Camera3),
            ["--config", "c.toml", "--camera", "3"]
        );
        assert_eq!(l.args(Sender::Tracker), ["--config", "c.toml"]);
        assert_eq!(
            l.args(Sender::Controller),
            [
                "--config",
                "c.toml",
                "--maps",
                "m.vmmap",
                "--plan-camera",
                "1"
            ]
        );
    }

    #[test]
    fn learning_and_the_bare_chain_add_their_flags() {
        let mut l = launch();
        l.plan_camera = None;
        l.bare = true;
        l.learn = Some(LearnLaunch {
            targets: 300,
            save: "out.vmmap".into(),
            seed: 7,
            from_maps: true,
            servo_max_velocity_degps: 3600.0,
        });
        let servo = l.args(Sender::Servo);
        assert!(servo.ends_with(&[
            "--clamp-commands".to_string(),
            "--max-velocity-degps".into(),
            "3600".into(),
            "--bare".into()
        ]));
        let ctl = l.args(Sender::Controller).join(" ");
        assert_eq!(
            ctl,
            "--config c.toml --maps m.vmmap --learn 300 --save out.vmmap --seed 7 --learn-from-maps --bare"
        );
    }
}
