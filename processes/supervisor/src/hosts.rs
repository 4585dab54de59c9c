//! The group on two hosts (`supervisor run --host cell|control`, and
//! `--split`, which runs both here): which members each host runs, what its
//! bridge carries, the control host's supervisor as a child of the cell's,
//! and the link's faults (`cut:link@…+200ms`, `delay:link@…+5ms`).
//!
//! The cell host's supervisor leads: it runs the scenario, reads the
//! servo's and the tracker's reports, and writes the report, into which it
//! merges the control host's. Each supervisor starts, watches and restarts
//! its own members; each host has a bridge member (`zenoh_bridge`) that
//! carries joint states and observations to the controller and its commands
//! and status back, and, on the cell, answers its requests for frames with
//! obstacle views.

use crate::group::MEMBERS;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use vm_config::HostsConfig;
use vm_msgs::{service, Sender};
pub use vm_node::link::LinkState;

/// Which host this supervisor runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Host {
    /// The cell: the servo, the cameras, the tracker; leads the run.
    Cell,
    /// The controller's host.
    Control,
}

impl Host {
    /// Its name in `[hosts]` and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cell => "cell",
            Self::Control => "control",
        }
    }
}

/// The bridge member's name and heartbeat sender.
pub const BRIDGE: (&str, Sender) = ("bridge", Sender::Bridge);

/// The members `host` runs, in start order (the bridge first on the
/// control host, so that the controller's inputs are there when it is; last
/// on the cell, after what it reads).
pub fn members(host: Option<Host>, hosts: &HostsConfig) -> Vec<(&'static str, Sender)> {
    let on = |list: &[String]| -> Vec<(&'static str, Sender)> {
        MEMBERS
            .iter()
            .copied()
            .filter(|(n, _)| list.iter().any(|m| m == n))
            .collect()
    };
    match host {
        None => MEMBERS.to_vec(),
        Some(Host::Cell) => {
            let mut m = on(&hosts.cell);
            m.push(BRIDGE);
            m
        }
        Some(Host::Control) => {
            let mut m = vec![BRIDGE];
            m.extend(on(&hosts.control));
            m
        }
    }
}

/// Where a host's bridge finds the other: the endpoint it listens on (the
/// cell) or connects to (the control host).
#[derive(Clone, Debug, PartialEq)]
pub struct LinkEnds {
    /// The endpoint.
    pub endpoint: String,
    /// Multicast scouting too.
    pub scout: bool,
}

/// The bridge's arguments on `host` (after `--config`): what it carries,
/// its endpoint, its control and stats files.
pub fn bridge_args(host: Host, ends: &LinkEnds, control: &Path, stats: &Path) -> Vec<String> {
    let mut a = Vec::new();
    let (outs, ins): (&[&str], &[&str]) = match host {
        Host::Cell => (
            &[service::JOINT_STATE, service::OBSERVATION],
            &[service::JOINT_COMMAND, service::CONTROLLER_STATUS],
        ),
        Host::Control => (
            &[service::JOINT_COMMAND, service::CONTROLLER_STATUS],
            &[
                service::JOINT_STATE,
                service::OBSERVATION,
                service::OBSTACLE_VIEW,
            ],
        ),
    };
    for s in outs {
        a.extend(["--out".to_string(), s.to_string()]);
    }
    for s in ins {
        a.extend(["--in".to_string(), s.to_string()]);
    }
    match host {
        Host::Cell => {
            a.push("--views".into());
            a.extend(["--listen".into(), ends.endpoint.clone()]);
        }
        Host::Control => a.extend(["--connect".into(), ends.endpoint.clone()]),
    }
    if ends.scout {
        a.push("--scout".into());
    }
    a.extend(["--control".into(), control.display().to_string()]);
    a.extend(["--stats".into(), stats.display().to_string()]);
    a
}

/// What a link fault does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinkAction {
    /// Nothing crosses for this long, s.
    Cut(f64),
    /// One direction this much slower, µs, from then on (the cell's
    /// arrivals through its bridge, or what leaves it through `tc netem`).
    Delay(u64),
}

/// A fault on the link between the hosts: `cut:link@2s+200ms` (cut at 2 s
/// for 200 ms), `delay:link@moving+0.5s+5ms` (from then on, 5 ms more one
/// way).
#[derive(Clone, Debug, PartialEq)]
pub struct LinkFault {
    /// What it does.
    pub action: LinkAction,
    /// Seconds after the group is up, or after the arm first follows a
    /// route (`moving`).
    pub at_s: f64,
    /// Counted from the first cycle that follows a route.
    pub moving: bool,
    /// As given.
    pub spec: String,
}

impl LinkFault {
    /// Whether `text` is meant as a link fault (`…:link@…`).
    pub fn is_link(text: &str) -> bool {
        text.split_once(':')
            .is_some_and(|(_, r)| r.starts_with("link@"))
    }
}

impl std::str::FromStr for LinkFault {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "{text:?}: expected cut:link@SECONDS+MILLISms or delay:link@SECONDS+MILLISms \
                 (SECONDS may be moving+SECONDS), e.g. cut:link@moving+0.3s+200ms"
            )
        };
        let (action, rest) = text.split_once(':').ok_or_else(bad)?;
        let at = rest.strip_prefix("link@").ok_or_else(bad)?;
        let (at, ms) = at.rsplit_once('+').ok_or_else(bad)?;
        let ms: f64 = ms
            .strip_suffix("ms")
            .ok_or_else(bad)?
            .parse()
            .map_err(|_| bad())?;
        let (moving, at) = match at.strip_prefix("moving+") {
            Some(r) => (true, r),
            None => (false, at.strip_prefix("moving").map_or(at, |_| "")),
        };
        let at_s: f64 = at.trim_end_matches('s').parse().map_err(|_| bad())?;
        if !(at_s >= 0.0 && at_s.is_finite() && ms > 0.0 && ms <= 60_000.0) {
            return Err(bad());
        }
        let action = match action {
            "cut" => LinkAction::Cut(ms / 1e3),
            "delay" => LinkAction::Delay((ms * 1e3).round() as u64),
            _ => return Err(bad()),
        };
        Ok(Self {
            action,
            at_s,
            moving,
            spec: text.to_string(),
        })
    }
}

/// What became of a link fault, for the report.
#[derive(Clone, Debug, Default, Serialize)]
pub struct LinkFaultReport {
    /// As given.
    pub fault: String,
    /// What made it: the veth pair (down), `tc netem`, or the bridge
    /// (its control file).
    pub by: &'static str,
    /// When the link was cut or delayed, s after the group was up.
    pub injected_s: Option<f64>,
    /// When a cut link was restored, s after the group was up.
    pub restored_s: Option<f64>,
    /// From the cut to the first cycle the servo held (no command by its
    /// deadline), ms.
    pub held_after_ms: Option<f64>,
    /// How late past its deadline the servo's tick that held woke, µs (the
    /// hold itself is that tick's: it never waits for more).
    pub hold_past_deadline_us: Option<f64>,
    /// Cycles missed from the injection until the loop closed in time
    /// again (a cut), or to the run's end (a delay).
    pub missed_cycles: u64,
    /// Of those, the cycles in which the servo acted on a command that came
    /// late (young enough; it holds on the others).
    pub late_cycles: u64,
    /// A cut: from the restore to the first cycle closed in time again, ms.
    pub recovered_after_ms: Option<f64>,
    /// Collisions from the injection to the run's end.
    pub collisions_after: u64,
}

struct PendingLink {
    fault: LinkFault,
    /// When injected: (the instant, `now_ns`), and the collisions then.
    injected: Option<(Instant, u64, u64)>,
    restored: Option<(Instant, u64)>,
    report: LinkFaultReport,
}

/// The link's faults: writes the cell bridge's control file when each is
/// due and times what the cycles show.
pub struct LinkFaults {
    pending: Vec<PendingLink>,
    control: PathBuf,
    moving_since: Option<f64>,
}

impl LinkFaults {
    /// The faults of a run, written to the bridge's control file `control`.
    pub fn new(faults: &[LinkFault], control: PathBuf) -> Self {
        let pending = faults
            .iter()
            .map(|f| PendingLink {
                fault: f.clone(),
                injected: None,
                restored: None,
                report: LinkFaultReport {
                    fault: f.spec.clone(),
                    ..Default::default()
                },
            })
            .collect();
        Self {
            pending,
            control,
            moving_since: None,
        }
    }

    /// Sets the link: on the veth pair of `netns` if there is one (a delay
    /// by `tc netem`, where the kernel has it), else through the cell
    /// bridge's control file. Says how.
    fn apply(&self, state: LinkState, netns: Option<&Netns>) -> Result<&'static str, String> {
        let by_file = || {
            state
                .write(&self.control)
                .map(|()| "the bridge")
                .map_err(|e| format!("writing {}: {e}", self.control.display()))
        };
        match (netns, state) {
            (None, _) => by_file(),
            (Some(n), LinkState::Up) => n.cut(false).map(|()| "the veth pair"),
            (Some(n), LinkState::Cut) => n.cut(true).map(|()| "the veth pair"),
            (Some(n), LinkState::Delay(us)) => match n.delay(us) {
                Ok(()) => Ok("tc netem"),
                Err(e) => {
                    tracing::info!("no netem ({e}): the bridge delays instead");
                    by_file()
                }
            },
        }
    }

    /// One pass, `since` s after the start; `following`: the controller
    /// follows a route; `collisions`: so far; `netns`: the split's link.
    pub fn step(
        &mut self,
        since: f64,
        following: bool,
        collisions: u64,
        t0_elapsed: f64,
        netns: Option<&Netns>,
    ) {
        if self.moving_since.is_none() && following {
            self.moving_since = Some(since);
        }
        for k in 0..self.pending.len() {
            let p = &self.pending[k];
            if p.injected.is_none() {
                let due = match (p.fault.moving, self.moving_since) {
                    (false, _) => since >= p.fault.at_s,
                    (true, Some(t)) => since >= t + p.fault.at_s,
                    (true, None) => false,
                };
                if !due {
                    continue;
                }
                let state = match p.fault.action {
                    LinkAction::Cut(_) => LinkState::Cut,
                    LinkAction::Delay(us) => LinkState::Delay(us),
                };
                let by = match self.apply(state, netns) {
                    Ok(by) => by,
                    Err(e) => {
                        tracing::warn!("{}: {e}", p.fault.spec);
                        "nothing (it failed)"
                    }
                };
                tracing::info!("link: {} at {since:.2} s, by {by}", p.fault.spec);
                let p = &mut self.pending[k];
                p.report.by = by;
                p.injected = Some((Instant::now(), vm_ipc::now_ns(), collisions));
                p.report.injected_s = Some(t0_elapsed);
                continue;
            }
            if let (LinkAction::Cut(for_s), Some((at, _, _)), None) =
                (p.fault.action, p.injected, p.restored)
            {
                if at.elapsed() >= Duration::from_secs_f64(for_s) {
                    if let Err(e) = self.apply(LinkState::Up, netns) {
                        tracing::warn!("restoring the link: {e}");
                    }
                    tracing::info!("link: restored after {:.0} ms", for_s * 1e3);
                    let p = &mut self.pending[k];
                    p.restored = Some((Instant::now(), vm_ipc::now_ns()));
                    p.report.restored_s = Some(t0_elapsed);
                }
            }
        }
    }

    /// One finished cycle: its close stamp (the servo's tick), whether it
    /// missed, how late that tick woke, whether the servo acted on a late
    /// command instead.
    pub fn cycle(&mut self, tick_ns: u64, missed: bool, tick_late_ns: u64, late: bool) {
        for p in &mut self.pending {
            let Some((_, at_ns, _)) = p.injected else {
                continue;
            };
            if tick_ns <= at_ns {
                continue;
            }
            let r = &mut p.report;
            if r.recovered_after_ms.is_some() {
                continue;
            }
            if missed {
                r.missed_cycles += 1;
                r.late_cycles += late as u64;
                if r.held_after_ms.is_none() {
                    r.held_after_ms = Some((tick_ns - at_ns) as f64 / 1e6);
                    r.hold_past_deadline_us = Some(tick_late_ns as f64 / 1e3);
                }
            } else if let Some((_, back_ns)) = p.restored.filter(|(_, b)| tick_ns > *b) {
                r.recovered_after_ms = Some((tick_ns - back_ns) as f64 / 1e6);
            }
        }
    }

    /// What became of each, `collisions` at the end.
    pub fn reports(self, collisions: u64) -> Vec<LinkFaultReport> {
        self.pending
            .into_iter()
            .map(|mut p| {
                if let Some((_, _, c0)) = p.injected {
                    p.report.collisions_after = collisions.saturating_sub(c0);
                }
                p.report
            })
            .collect()
    }
}

/// The link of `--split` where this machine allows it: the control host's
/// supervisor in a network namespace of its own, joined to this one by a
/// veth pair with a /30 of its own, so that the bridges talk TCP over a
/// real interface, which a fault takes down (`ip link set … down`) or
/// slows (`tc qdisc … netem delay`). Removed on drop (the namespace takes
/// its end of the pair with it).
#[derive(Debug)]
pub struct Netns {
    /// The namespace (`ip netns`).
    pub name: String,
    /// This side's interface.
    pub host_if: String,
    /// The cell's address (this side).
    pub cell_ip: String,
    /// The control host's address (in the namespace).
    pub control_ip: String,
    netem: std::cell::Cell<bool>,
}

fn ip(args: &[&str]) -> Result<(), String> {
    run_tool("ip", args)
}

fn run_tool(tool: &str, args: &[&str]) -> Result<(), String> {
    let out = std::process::Command::new(tool)
        .args(args)
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("{tool}: {e}"))?;
    match out.status.success() {
        true => Ok(()),
        false => Err(format!(
            "{tool} {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        )),
    }
}

impl Netns {
    /// Makes the namespace and the pair for a run tagged `tag` (unique on
    /// this machine while it runs: the supervisor's pid), or says why not.
    pub fn create(tag: u32) -> Result<Self, String> {
        // 10.213.0.0/16 in /30s: 16,384 runs side by side.
        let k = tag % 16_384;
        let base = (k * 4) as u16;
        let (hi, lo) = (base >> 8, base & 0xff);
        let n = Self {
            name: format!("vm-split-{tag}"),
            host_if: format!("vmc{tag}"),
            cell_ip: format!("10.213.{hi}.{}", lo + 1),
            control_ip: format!("10.213.{hi}.{}", lo + 2),
            netem: std::cell::Cell::new(false),
        };
        let peer = format!("vmk{tag}");
        let made = (|| {
            ip(&["netns", "add", &n.name])?;
            ip(&[
                "link", "add", &n.host_if, "type", "veth", "peer", "name", &peer,
            ])?;
            ip(&["link", "set", &peer, "netns", &n.name])?;
            ip(&[
                "addr",
                "add",
                &format!("{}/30", n.cell_ip),
                "dev",
                &n.host_if,
            ])?;
            ip(&["link", "set", &n.host_if, "up"])?;
            let inside = |args: &[&str]| {
                let mut a = vec!["netns", "exec", &n.name, "ip"];
                a.extend_from_slice(args);
                ip(&a)
            };
            inside(&["addr", "add", &format!("{}/30", n.control_ip), "dev", &peer])?;
            inside(&["link", "set", &peer, "up"])?;
            inside(&["link", "set", "lo", "up"])
        })();
        match made {
            Ok(()) => Ok(n),
            Err(e) => Err(e), // `n` drops: what was made goes
        }
    }

    /// The command that runs `program` in the namespace.
    pub fn exec_prefix(&self) -> [String; 3] {
        ["netns".into(), "exec".into(), self.name.clone()]
    }

    /// Takes the link down (`true`) or up again.
    pub fn cut(&self, down: bool) -> Result<(), String> {
        ip(&[
            "link",
            "set",
            &self.host_if,
            if down { "down" } else { "up" },
        ])
    }

    /// Adds `us` of delay to what leaves the cell's side (0: none).
    pub fn delay(&self, us: u64) -> Result<(), String> {
        let dev = self.host_if.as_str();
        if us == 0 {
            self.netem.set(false);
            return run_tool("tc", &["qdisc", "del", "dev", dev, "root"]);
        }
        let verb = if self.netem.get() { "change" } else { "add" };
        let d = format!("{us}us");
        run_tool(
            "tc",
            &["qdisc", verb, "dev", dev, "root", "netem", "delay", &d],
        )?;
        self.netem.set(true);
        Ok(())
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = ip(&["link", "del", &self.host_if]);
        let _ = ip(&["netns", "del", &self.name]);
    }
}

/// The control host's supervisor, started by the cell's for `--split`.
pub struct Follower {
    child: std::process::Child,
    /// Where it writes its report.
    pub report: PathBuf,
}

impl Follower {
    /// Starts `supervisor run --host control` with `args`, allowed on
    /// `cpus` (this process has left the cycle CPU by now; the other
    /// supervisor picks its own).
    pub fn start(
        args: &[String],
        report: PathBuf,
        cpus: &[usize],
        netns: Option<&Netns>,
    ) -> anyhow::Result<Self> {
        use std::os::unix::process::CommandExt;
        let exe = std::env::current_exe()?;
        let mut cmd = match netns {
            Some(n) => {
                let mut c = std::process::Command::new("ip");
                c.args(n.exec_prefix()).arg(&exe);
                c
            }
            None => std::process::Command::new(&exe),
        };
        cmd.args(args)
            .args(["--report".to_string(), report.display().to_string()])
            .stdin(std::process::Stdio::null());
        // SAFETY: a zeroed cpu_set_t is empty; CPU_SET writes within it.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &c in cpus {
            unsafe { libc::CPU_SET(c, &mut set) };
        }
        // SAFETY: child_pre_exec and sched_setaffinity are
        // async-signal-safe system calls.
        unsafe {
            cmd.pre_exec(move || {
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
                vm_ipc::child_pre_exec()
            });
        }
        let child = cmd
            .spawn()
            .map_err(|e| anyhow::anyhow!("starting {}: {e}", exe.display()))?;
        Ok(Self { child, report })
    }

    /// Whether it has exited (with its status).
    pub fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// Stops it (SIGTERM: it stops its members and writes its report) and
    /// reads its report.
    pub fn stop(mut self, grace: Duration) -> Result<serde_json::Value, String> {
        crate::launch::stop_child(&mut self.child, grace);
        let text = std::fs::read_to_string(&self.report)
            .map_err(|e| format!("the control host's report {}: {e}", self.report.display()))?;
        let _ = std::fs::remove_file(&self.report);
        serde_json::from_str(&text).map_err(|e| format!("the control host's report: {e}"))
    }
}

/// The parts of the control host's report that the merged report keeps.
pub fn control_summary(r: &serde_json::Value) -> serde_json::Value {
    let keep = [
        "host",
        "members",
        "ended",
        "failure",
        "restarts",
        "events",
        "faults",
        "heartbeat_gap_ms",
        "dropped_messages",
        "bridge",
        "realtime_priority",
        "cycle_cpu",
        "wall_s",
    ];
    let mut out = serde_json::Map::new();
    for k in keep {
        if let Some(v) = r.get(k) {
            out.insert(k.to_string(), v.clone());
        }
    }
    serde_json::Value::Object(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_faults_parse_with_their_length() {
        let f: LinkFault = "cut:link@moving+0.3s+200ms".parse().unwrap();
        assert_eq!(
            (f.action, f.at_s, f.moving),
            (LinkAction::Cut(0.2), 0.3, true)
        );
        let f: LinkFault = "delay:link@2+5ms".parse().unwrap();
        assert_eq!(
            (f.action, f.at_s, f.moving),
            (LinkAction::Delay(5000), 2.0, false)
        );
        for bad in [
            "cut:link@2s",
            "cut:link@2s+0ms",
            "cut:link@2s+5",
            "nap:link@2s+5ms",
            "cut:link@-1s+5ms",
            "cut:camera1@2s+5ms",
        ] {
            assert!(bad.parse::<LinkFault>().is_err(), "{bad} was taken");
        }
        assert!(LinkFault::is_link("cut:link@2s+5ms"));
        assert!(!LinkFault::is_link("kill:camera1@2s"));
    }

    #[test]
    fn each_host_runs_its_members_and_a_bridge() {
        let doc = vm_config::Document::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/default.toml"
        ))
        .unwrap();
        let h = doc.hosts().unwrap();
        let names = |host| {
            members(Some(host), &h)
                .iter()
                .map(|m| m.0)
                .collect::<Vec<_>>()
        };
        assert_eq!(
            names(Host::Cell),
            ["servo", "camera1", "camera2", "camera3", "tracker", "bridge"]
        );
        assert_eq!(names(Host::Control), ["bridge", "controller"]);
        assert_eq!(members(None, &h).len(), MEMBERS.len());
        let ends = LinkEnds {
            endpoint: "tcp/127.0.0.1:1".into(),
            scout: false,
        };
        let cell = bridge_args(Host::Cell, &ends, Path::new("c"), Path::new("s")).join(" ");
        assert!(cell.contains("--views") && cell.contains("--listen tcp/127.0.0.1:1"));
        assert!(!cell.contains("camera_frame"), "frames never cross: {cell}");
        let ctl = bridge_args(Host::Control, &ends, Path::new("c"), Path::new("s")).join(" ");
        assert!(ctl.contains("--in visuomotor/v1/obstacle_view") && ctl.contains("--connect"));
    }
}
