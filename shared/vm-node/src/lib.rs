//! [internal] The stage runner: what every member process of the group does
//! the same way, held once.
//!
//! - [`main`]: logging, the command line (a bad value is one line and exit
//!   2), and the exit code of the body ([`BadInput`] → 2, other errors → 1).
//! - [`member_run_id`]: the supervisor's run id, or a refusal to run loose
//!   (unless `--standalone`).
//! - [`load_document`], [`config_part`], [`load_group`]: the config file
//!   and the parts a process reads, as bad input on failure.
//! - [`Node`] and [`run`]: the lifecycle around a [`Stage`]. `run` owns the
//!   loop: real-time entry, the ready heartbeat, the trigger (an absolute
//!   deadline for the clock master, an event for the others), the stage's
//!   step, a keep-alive heartbeat when a stage is quiet, and the stop on
//!   SIGTERM/SIGINT or when the supervisor is gone.
//!
//! - [`outln!`] and [`errln!`]: `println!` and `eprintln!` that do not
//!   panic when the stream is gone (`supervisor run … | head`, a closed
//!   terminal); the run goes on, its report is a file.
//! - [`writable`]: whether an output path can be written, asked before the
//!   work that fills it.
//!
//! A library, not a framework: a stage is a plain struct whose step is
//! called after each wake-up, and the cycle's logic stays in the process
//! crates' IPC-free types (`servo_sim::Hardware`, `tracker::MarkerTracker`,
//! `vm_control::Controller`), tested without any of this.
//!
//! ```no_run
//! use vm_node::{Node, Stage, Wake};
//! struct Quiet;
//! impl Stage for Quiet {
//!     fn wake(&self) -> Wake<'_> {
//!         Wake::At(vm_ipc::now_ns() + 1_000_000)
//!     }
//!     fn step(&mut self, node: &mut Node, _event: bool) -> anyhow::Result<()> {
//!         node.hb.cycle();
//!         Ok(())
//!     }
//! }
//! let run = vm_node::member_run_id("quiet", true).unwrap();
//! let node = Node::open(run, "quiet", vm_msgs::Sender::Tracker).unwrap();
//! vm_node::run(node, &mut Quiet).unwrap();
//! ```
#![deny(missing_docs)]

pub mod link;
pub mod writable;

use vm_ipc::{
    parse_run_id, Heartbeater, Ipc, Listen, ParentWatch, Termination, ENV_PERIOD_US,
    ENV_RENDER_AHEAD, ENV_RUN_ID,
};
use vm_msgs::{RunId, Sender};

/// A stage with nothing to do sends a heartbeat at least this often.
pub const KEEP_ALIVE_NS: u64 = 5_000_000;

/// An error caused by bad input (a config, a map file, a command-line
/// value): the process exits with code 2 instead of 1.
#[derive(Debug)]
pub struct BadInput(pub String);

impl core::fmt::Display for BadInput {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadInput {}

/// `println!` that drops the line when stdout is gone instead of panicking
/// (`println!` panics on a write error, such as a closed pipe's `EPIPE`:
/// Rust ignores `SIGPIPE`). A supervisor whose reader went away keeps
/// running its group and writes its report; its members stop cleanly.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stdout(), $($arg)*);
    }};
}

/// `eprintln!` that drops the line when stderr is gone (see [`outln!`]).
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stderr(), $($arg)*);
    }};
}

/// Runs a process's `main` body: prints an error on one line, prefixed by
/// the program's name, and exits 2 for [`BadInput`], 1 otherwise.
pub fn run_main(program: &str, body: impl FnOnce() -> anyhow::Result<()>) -> ! {
    match body() {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            errln!("{program}: error: {msg}");
            let bad = e.chain().any(|c| c.is::<BadInput>());
            std::process::exit(if bad { 2 } else { 1 });
        }
    }
}

/// Reads and parses a config file, as bad input on failure. A process then
/// validates only the parts it uses ([`config_part`], [`load_group`]).
pub fn load_document(path: &std::path::Path) -> anyhow::Result<vm_config::Document> {
    config_part(vm_config::Document::load(path))
}

/// A validated part of the config, as bad input on failure.
pub fn config_part<T>(part: Result<T, vm_config::ConfigError>) -> anyhow::Result<T> {
    part.map_err(|e| anyhow::Error::new(BadInput(e.to_string())))
}

/// The group's settings of `doc`. The supervisor may override the cycle
/// period for a run with the environment variable [`ENV_PERIOD_US`], and
/// whether the cameras render ahead with [`ENV_RENDER_AHEAD`].
pub fn load_group(doc: &vm_config::Document) -> anyhow::Result<vm_config::GroupConfig> {
    let mut group = config_part(doc.group())?;
    if let Ok(v) = std::env::var(ENV_PERIOD_US) {
        let p: u64 = v
            .parse()
            .map_err(|_| BadInput(format!("{ENV_PERIOD_US}={v:?} is not a whole number of µs")))?;
        if !(100..=100_000).contains(&p) {
            return Err(BadInput(format!("{ENV_PERIOD_US}={p}: must be in [100, 100000]")).into());
        }
        group.period_us = p;
    }
    if let Ok(v) = std::env::var(ENV_RENDER_AHEAD) {
        group.render_ahead = v
            .parse()
            .map_err(|_| BadInput(format!("{ENV_RENDER_AHEAD}={v:?}: must be true or false")))?;
    }
    Ok(group)
}

/// Logging to stderr, filtered by `RUST_LOG` (default: info, and Zenoh's
/// own crates, in the bridge, only errors: their warnings are a peer not
/// there yet, which they retry, and the bridge says when a route stalls).
pub fn init_logging() {
    const DEFAULT: &str = "info,zenoh=error,zenoh_transport=error,zenoh_link_tcp=error,\
        zenoh_link_unixsock_stream=error,zenoh_runtime=error,zenoh_config=error";
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // A write error (stderr gone) drops the event; the default reports
        // it with `eprintln!`, which then panics.
        .log_internal_errors(false)
        .with_target(false)
        .try_init();
}

/// Parses the command line; a bad value is [`BadInput`] (exit 2) with
/// clap's first line, `--help` and `--version` print and exit 0.
pub fn parse_args<A: clap::Parser>() -> anyhow::Result<A> {
    A::try_parse().map_err(|e| {
        if e.use_stderr() {
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("bad command line");
            anyhow::Error::new(BadInput(first.trim_start_matches("error: ").to_string()))
        } else {
            let _ = e.print();
            std::process::exit(0);
        }
    })
}

/// The run id of a member process: the one its supervisor handed down in
/// [`ENV_RUN_ID`]. Without one, a member refuses to run (bad input, exit 2)
/// unless `standalone` (its `--standalone` flag, for debugging by hand):
/// then it is [`RunId::STANDALONE`], so it talks only to other standalone
/// members, never to a supervised run.
pub fn member_run_id(program: &str, standalone: bool) -> Result<RunId, BadInput> {
    match std::env::var(ENV_RUN_ID) {
        Ok(v) => parse_run_id(&v).map_err(BadInput),
        Err(_) if standalone => {
            tracing::warn!(
                "{program}: standalone, run id {}: no supervisor watches this process",
                RunId::STANDALONE
            );
            Ok(RunId::STANDALONE)
        }
        Err(_) => Err(BadInput(format!(
            "started without a supervisor's run id ({ENV_RUN_ID}): {program} is a member of the group that `supervisor run` starts; pass --standalone to run it alone for debugging"
        ))),
    }
}

/// Runs a member's `main`: freed memory kept for reuse
/// ([`vm_ipc::keep_freed_memory`]), logging, the command line into `A`,
/// then `body`;
/// exits with `body`'s code (see [`run_main`]).
pub fn main<A: clap::Parser>(program: &str, body: impl FnOnce(A) -> anyhow::Result<()>) -> ! {
    vm_ipc::keep_freed_memory();
    vm_ipc::load_config_file();
    init_logging();
    run_main(program, || body(parse_args::<A>()?))
}

/// What wakes a stage next.
pub enum Wake<'a> {
    /// The time (`vm_ipc::now_ns`'s clock) to wake at: a period.
    At(u64),
    /// An event on this listener, or the time, whichever comes first.
    Event(&'a Listen, u64),
}

/// One member's cycle: woken by [`Stage::wake`], it does its work in
/// [`Stage::step`] and sends its heartbeat through the node.
pub trait Stage {
    /// What wakes it next (asked before every wait).
    fn wake(&self) -> Wake<'_>;
    /// After a wake-up; `event` says whether an event came (always false
    /// for [`Wake::At`]). An error stops the process (exit 1).
    fn step(&mut self, node: &mut Node, event: bool) -> anyhow::Result<()>;
}

/// A member's node in the run: its ports' node, its run id, its heartbeat,
/// and the watches that end it.
pub struct Node {
    /// The iceoryx2 node (open the stage's ports on it).
    pub ipc: Ipc,
    /// The run this member belongs to.
    pub run: RunId,
    /// The heartbeat; the stage counts its cycles and drops into it.
    pub hb: Heartbeater,
    term: Termination,
    parent: ParentWatch,
}

impl Node {
    /// The node `name` of run `run`, sending heartbeats as `sender`, on
    /// the prefix and root the environment names.
    pub fn open(run: RunId, name: &str, sender: Sender) -> anyhow::Result<Self> {
        let term = Termination::install();
        let parent = ParentWatch::new();
        let ipc = Ipc::from_env(name)?;
        let hb = Heartbeater::new(&ipc, run, sender)?;
        Ok(Self {
            ipc,
            run,
            hb,
            term,
            parent,
        })
    }

    /// False once a stop signal came or the supervisor is gone.
    #[inline]
    pub fn running(&mut self) -> bool {
        !self.term.requested() && !self.parent.orphaned()
    }
}

/// Runs `stage` until the process is told to stop: moves onto the cycle
/// CPU and enters real-time scheduling (if the supervisor named them),
/// reports ready,
/// then waits, steps and keeps the heartbeat alive.
pub fn run(mut node: Node, stage: &mut impl Stage) -> anyhow::Result<()> {
    if let Some(Err((cpu, e))) = vm_ipc::enter_cycle_cpu() {
        tracing::warn!("cannot run the cycle on CPU {cpu} ({e}): the scheduler places it");
    }
    vm_ipc::enter_realtime();
    vm_ipc::exact_timers();
    node.hb.beat(0, 0); // ready
    while node.running() {
        let event = match stage.wake() {
            Wake::At(t) => {
                vm_ipc::sleep_until_ns(t);
                false
            }
            Wake::Event(listener, until) => vm_ipc::wait_event_until(listener, until),
        };
        stage.step(&mut node, event)?;
        node.hb.keep_alive(KEEP_ALIVE_NS);
    }
    Ok(())
}

/// Rewrites a member's stats file (the recorder's, the bridge's): in
/// place, as one page of JSON padded with spaces, so that a full disk
/// (often the recording's own) still takes it, its block allocated when the
/// file was first written; and a page is written whole or not at all, so
/// the supervisor never reads half of one. Longer stats replace the file by
/// a rename (a page written after them cuts the file to the page).
pub fn write_stats_file(path: &std::path::Path, text: &str) {
    use std::os::unix::fs::FileExt;
    const PAGE: usize = 4096;
    if text.len() < PAGE {
        let mut page = [b' '; PAGE];
        page[..text.len()].copy_from_slice(text.as_bytes());
        page[PAGE - 1] = b'\n';
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(path);
        let written = file.and_then(|f| {
            f.write_all_at(&page, 0)?;
            if f.metadata()?.len() > PAGE as u64 {
                f.set_len(PAGE as u64)?;
            }
            Ok(())
        });
        if written.is_ok() {
            return;
        }
    }
    let tmp = path.with_extension("json.tmp");
    if std::fs::write(&tmp, text).is_ok() {
        let _ = std::fs::rename(&tmp, path);
    } else {
        let _ = std::fs::remove_file(&tmp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_member_without_a_run_id_refuses_unless_standalone() {
        // The only test in this binary that touches VM_RUN_ID.
        std::env::remove_var(ENV_RUN_ID);
        let e = member_run_id("servo_sim", false).unwrap_err().0;
        assert!(e.contains("--standalone") && e.contains(ENV_RUN_ID), "{e}");
        assert_eq!(member_run_id("servo_sim", true).unwrap(), RunId::STANDALONE);
        std::env::set_var(ENV_RUN_ID, "nothex");
        assert!(
            member_run_id("servo_sim", true).is_err(),
            "a bad id is never standalone"
        );
        std::env::remove_var(ENV_RUN_ID);
    }

    #[test]
    fn a_stats_file_reads_back_as_its_last_text() {
        let path = std::env::temp_dir().join(format!("vm-stats-{}.json", std::process::id()));
        let long = format!("{{\"x\": \"{}\"}}", "a".repeat(5000));
        for text in ["{\"a\": 1}", long.as_str(), "{\"b\": 2}"] {
            write_stats_file(&path, text);
            let back = std::fs::read_to_string(&path).unwrap();
            assert_eq!(back.trim_end(), text);
        }
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn bad_input_is_told_apart_from_other_errors() {
        let e: anyhow::Error = anyhow::Error::new(BadInput("x".into())).context("loading");
        assert!(e.chain().any(|c| c.is::<BadInput>()));
    }
}
