//! [internal] The process group's plumbing, shared by every process:
//!
//! - [`Ipc`]: the iceoryx2 node of a process, with the prefix and root path
//!   the supervisor hands down (environment variables [`ENV_PREFIX`] and
//!   [`ENV_ROOT`]), so that runs and tests do not see each other;
//! - one set of service settings per message ([`Ipc::publisher`],
//!   [`Ipc::subscriber`], [`Ipc::notifier`], [`Ipc::listener`]), so that
//!   every opener agrees;
//! - the clock ([`now_ns`]) and absolute-deadline sleep ([`sleep_until_ns`]);
//! - [`Termination`] (SIGTERM/SIGINT as a flag) and [`ParentWatch`] (exit
//!   when the supervisor is gone, besides `PR_SET_PDEATHSIG`);
//! - the run's [`RunId`] ([`ENV_RUN_ID`], [`member_run_id`]) and
//!   [`latest_from`], which takes only the run's own messages from the
//!   expected sender and counts the rest;
//! - [`cleanup_dead_nodes`] and [`remove_run_files`] for the supervisor and
//!   tests.
//!
//! Nothing here allocates after set-up.
#![deny(missing_docs)]

use core::time::Duration;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use vm_msgs::{Dropped, Message, RunId, Sender};

/// Environment variable with the iceoryx2 file prefix of the run.
pub const ENV_PREFIX: &str = "VM_IPC_PREFIX";
/// Environment variable with the iceoryx2 root path of the run.
pub const ENV_ROOT: &str = "VM_IPC_ROOT";
/// Default prefix when the environment names none.
pub const DEFAULT_PREFIX: &str = "vm_";

/// A publisher of message `T`.
pub type Pub<T> = Publisher<ipc::Service, T, ()>;
/// A subscriber of message `T`.
pub type Sub<T> = Subscriber<ipc::Service, T, ()>;
/// An event notifier.
pub type Notify = Notifier<ipc::Service>;
/// An event listener.
pub type Listen = Listener<ipc::Service>;
/// iceoryx2's config (prefix, root path, …).
pub type IceoryxConfig = Config;

/// Why the plumbing failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// iceoryx2 refused (what was being done, its reason).
    #[error("iceoryx2: {0}: {1}")]
    Iceoryx(String, String),
    /// A bad name, prefix or path.
    #[error("{0}")]
    Name(String),
}

fn ice<E: core::fmt::Debug>(what: &str) -> impl FnOnce(E) -> IpcError + '_ {
    move |e| IpcError::Iceoryx(what.to_string(), format!("{e:?}"))
}

/// How much a subscriber buffers, and how many ports a service admits.
#[derive(Clone, Copy, Debug)]
pub struct Qos {
    /// Samples a subscriber holds per publisher (the oldest is overwritten).
    pub buffer: usize,
    /// Publishers the service admits (a restarted process needs a second slot
    /// until the dead one is cleaned up).
    pub publishers: usize,
    /// Subscribers the service admits.
    pub subscribers: usize,
}

impl Qos {
    /// The cycle path: the latest sample or two.
    pub const CYCLE: Self = Self {
        buffer: 2,
        publishers: 4,
        subscribers: 8,
    };
    /// Camera frames: few readers (the tracker, the controller's planner),
    /// so that each camera's pool of 256 KiB samples stays small.
    pub const FRAME: Self = Self {
        buffer: 2,
        publishers: 2,
        subscribers: 3,
    };
    /// Reports and heartbeats the supervisor drains every few milliseconds.
    pub const REPORT: Self = Self {
        buffer: 1024,
        publishers: 16,
        subscribers: 4,
    };
}

/// The settings of each service (one place, so every opener agrees).
pub fn qos_of(service: &str) -> Qos {
    use vm_msgs::service::*;
    match service {
        CYCLE_REPORT | TRACKER_REPORT | HEARTBEAT | CONTROLLER_STATUS => Qos::REPORT,
        s if CAMERA_FRAME.contains(&s) => Qos::FRAME,
        _ => Qos::CYCLE,
    }
}

/// A process's iceoryx2 node, with the run's prefix and root path.
pub struct Ipc {
    node: Node<ipc::Service>,
}

/// The iceoryx2 config of a run: `prefix` for every file it creates, `root`
/// for its directories (`None`: iceoryx2's default).
pub fn run_config(prefix: &str, root: Option<&str>) -> Result<Config, IpcError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| IpcError::Name(format!("bad iceoryx2 prefix {prefix:?}: {e:?}")))?;
    if let Some(root) = root {
        let mut r = root.to_string();
        if !r.ends_with('/') {
            r.push('/');
        }
        let p = Path::new(r.as_bytes())
            .map_err(|e| IpcError::Name(format!("bad iceoryx2 root path {root:?}: {e:?}")))?;
        config.global.set_root_path(&p);
    }
    Ok(config)
}

/// The run's iceoryx2 config from the environment.
pub fn env_config() -> Result<Config, IpcError> {
    let prefix = std::env::var(ENV_PREFIX).unwrap_or_else(|_| DEFAULT_PREFIX.to_string());
    let root = std::env::var(ENV_ROOT).ok();
    run_config(&prefix, root.as_deref())
}

impl Ipc {
    /// The node `name` of this process, configured from the environment.
    pub fn from_env(name: &str) -> Result<Self, IpcError> {
        Self::with_config(name, &env_config()?)
    }

    /// The node `name` with an explicit config.
    pub fn with_config(name: &str, config: &Config) -> Result<Self, IpcError> {
        let node_name = NodeName::new(name)
            .map_err(|e| IpcError::Name(format!("bad node name {name:?}: {e:?}")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(config)
            // Termination is ours to handle (see `Termination`).
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(ice("create node"))?;
        Ok(Self { node })
    }

    /// The node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    fn service_name(name: &str) -> Result<ServiceName, IpcError> {
        ServiceName::new(name).map_err(|e| IpcError::Name(format!("bad service {name:?}: {e:?}")))
    }

    fn pubsub<T: Copy + core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        IpcError,
    > {
        let q = qos_of(name);
        self.node
            .service_builder(&Self::service_name(name)?)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(q.buffer)
            .history_size(0)
            .max_publishers(q.publishers)
            .max_subscribers(q.subscribers)
            .max_nodes(q.publishers + q.subscribers + 4)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(ice(name))
    }

    /// A publisher on service `name`.
    pub fn publisher<T: Copy + core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
    ) -> Result<Pub<T>, IpcError> {
        self.pubsub::<T>(name)?
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(ice(name))
    }

    /// A subscriber on service `name`.
    pub fn subscriber<T: Copy + core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
    ) -> Result<Sub<T>, IpcError> {
        self.pubsub::<T>(name)?
            .subscriber_builder()
            .create()
            .map_err(ice(name))
    }

    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
        self.node
            .service_builder(&Self::service_name(name)?)
            .event()
            .max_notifiers(8)
            .max_listeners(8)
            .max_nodes(16)
            .event_id_max_value(16)
            .open_or_create()
            .map_err(ice(name))
    }

    /// A notifier on event service `name`.
    pub fn notifier(&self, name: &str) -> Result<Notify, IpcError> {
        self.event(name)?
            .notifier_builder()
            .create()
            .map_err(ice(name))
    }

    /// A listener on event service `name`.
    pub fn listener(&self, name: &str) -> Result<Listen, IpcError> {
        self.event(name)?
            .listener_builder()
            .create()
            .map_err(ice(name))
    }
}

/// The event id of camera `k` (1–3) on the frame event.
pub fn camera_event(k: usize) -> EventId {
    EventId::new(k)
}

/// Waits up to `timeout` for an event; true when one (or more) came. The
/// events themselves are drained: the data is in the samples. See
/// [`wait_event_until`].
pub fn wait_event(listener: &Listen, timeout: Duration) -> bool {
    let ns = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX / 2);
    wait_event_until(listener, now_ns().saturating_add(ns))
}

/// Waits for an event until `deadline_ns` ([`now_ns`]'s clock); true when
/// one (or more) came, drained like [`wait_event`].
///
/// iceoryx2's own `Listener::timed_wait` cannot be used for deadlines: it
/// sets `SO_RCVTIMEO` on the listener's socket, which the kernel counts in
/// jiffies, and on this machine any timeout under a few milliseconds came
/// back after 8 ms (`cargo run --release -p vm-ipc --example timed_wait`).
/// Here the socket is polled with `ppoll`, whose timeout is a
/// high-resolution timer, and the events are then taken without blocking.
pub fn wait_event_until(listener: &Listen, deadline_ns: u64) -> bool {
    let mut any = false;
    // SAFETY: the descriptor stays owned by the listener, which outlives
    // this call; it is only polled.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    // Take the events before polling, every time: a notifier sends a
    // datagram only when the listener's state is not "notified" already,
    // and a datagram can be taken while that state stays set, so a pending
    // event does not always leave the socket readable. After a `try_wait`
    // that found nothing, the next notification sends one.
    loop {
        if listener.try_wait(|_| any = true).is_err() {
            // Should not happen; do not spin on it until the deadline.
            sleep_until_ns(deadline_ns);
            return false;
        }
        if any {
            return true;
        }
        let now = now_ns();
        if now >= deadline_ns {
            return false;
        }
        let left = deadline_ns - now;
        let ts = libc::timespec {
            tv_sec: (left / 1_000_000_000) as libc::time_t,
            tv_nsec: (left % 1_000_000_000) as libc::c_long,
        };
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timeout, no signal mask.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
        if r == 0 {
            // Timed out; anything that came in the meantime still counts.
            let _ = listener.try_wait(|_| any = true);
            return any;
        }
        if r > 0 && pfd.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0 {
            // A socket that cannot be waited on: do not spin; sleep out the
            // deadline and take what came.
            sleep_until_ns(deadline_ns);
            let _ = listener.try_wait(|_| any = true);
            return any;
        }
        // Readable, or interrupted by a signal: take the events (a datagram
        // without a new event id is possible; then wait on).
    }
}

/// Drains a subscriber and returns the newest sample of run `run` from
/// `from`, if any. Every other sample (another run, another sender, another
/// protocol version) is dropped and counted in `dropped`: a stray publisher
/// on the service cannot hide the real sender's sample, since every sample
/// is looked at.
pub fn latest_from<T: Message>(
    sub: &Sub<T>,
    run: RunId,
    from: Sender,
    dropped: &mut Dropped,
) -> Option<T> {
    let mut last = None;
    while let Ok(Some(s)) = sub.receive() {
        match s.payload().header().check_origin(run, from) {
            Ok(()) => last = Some(*s.payload()),
            Err(why) => dropped.foreign(why),
        }
    }
    last
}

/// Environment variable with the run id (hex) the supervisor hands every
/// member it starts.
pub const ENV_RUN_ID: &str = "VM_RUN_ID";

/// The run id in `text` (16 hex digits, as [`RunId`] prints).
pub fn parse_run_id(text: &str) -> Result<RunId, BadInput> {
    u64::from_str_radix(text.trim(), 16)
        .map(RunId)
        .map_err(|_| {
            BadInput(format!(
                "{ENV_RUN_ID}={text:?} is not a run id (hex digits)"
            ))
        })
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

/// The run id of a member process: the one its supervisor handed down in
/// [`ENV_RUN_ID`]. Without one, a member refuses to run (bad input, exit 2)
/// unless `standalone` (its `--standalone` flag, for debugging by hand):
/// then it is [`RunId::STANDALONE`], so it talks only to other standalone
/// members, never to a supervised run.
pub fn member_run_id(program: &str, standalone: bool) -> Result<RunId, BadInput> {
    match std::env::var(ENV_RUN_ID) {
        Ok(v) => parse_run_id(&v),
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

/// Publishes one value (a copy into a loaned sample).
pub fn send<T: Copy + core::fmt::Debug + ZeroCopySend>(p: &Pub<T>, value: T) -> bool {
    match p.loan_uninit() {
        Ok(s) => s.write_payload(value).send().is_ok(),
        Err(_) => false,
    }
}

/// `CLOCK_MONOTONIC` now, ns.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `CLOCK_MONOTONIC` reads `deadline_ns` (an absolute deadline,
/// so lateness does not accumulate); returns at once if it has passed.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid pointers; TIMER_ABSTIME sleeps to the given instant.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
        if TERMINATE.load(Ordering::Relaxed) {
            return;
        }
    }
}

static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_terminate(_: libc::c_int) {
    TERMINATE.store(true, Ordering::Relaxed);
}

/// SIGTERM and SIGINT, turned into a flag the cycle loop polls.
pub struct Termination;

impl Termination {
    /// Installs the handlers.
    pub fn install() -> Self {
        // SAFETY: the handler only stores to an atomic, which is
        // async-signal-safe.
        unsafe {
            let mut sa: libc::sigaction = core::mem::zeroed();
            sa.sa_sigaction = on_terminate as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(libc::SIGTERM, &sa, core::ptr::null_mut());
            libc::sigaction(libc::SIGINT, &sa, core::ptr::null_mut());
        }
        Self
    }

    /// True once a termination signal has come.
    #[inline]
    pub fn requested(&self) -> bool {
        TERMINATE.load(Ordering::Relaxed)
    }
}

/// Notices when the process that started us is gone (the supervisor was
/// killed), as a second line behind `PR_SET_PDEATHSIG`. Asks the kernel only
/// on every 64th call, so a cycle loop that polls it makes no syscall per
/// cycle for it (at 1 kHz an orphan notices within 64 ms).
pub struct ParentWatch {
    parent: libc::pid_t,
    calls: u32,
}

impl ParentWatch {
    /// Remembers the current parent.
    pub fn new() -> Self {
        // SAFETY: getppid cannot fail.
        Self {
            parent: unsafe { libc::getppid() },
            calls: 0,
        }
    }

    /// True when our parent is no longer the one we started with.
    #[inline]
    pub fn orphaned(&mut self) -> bool {
        self.calls = self.calls.wrapping_add(1);
        // SAFETY: getppid cannot fail.
        self.calls.is_multiple_of(64) && unsafe { libc::getppid() != self.parent }
    }
}

impl Default for ParentWatch {
    fn default() -> Self {
        Self::new()
    }
}

/// For a child about to `exec`: its own process group (so a stop signal
/// reaches all it runs) and SIGKILL when the parent dies. To be called
/// between fork and exec only.
///
/// # Safety
/// Only async-signal-safe calls are made; call it from `pre_exec`.
pub unsafe fn child_pre_exec() -> std::io::Result<()> {
    // SAFETY: all calls are async-signal-safe syscalls.
    unsafe {
        if libc::setpgid(0, 0) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGKILL as libc::c_ulong,
            0,
            0,
            0,
        ) != 0
        {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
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

/// Publishes a process's [`vm_msgs::Heartbeat`]s.
pub struct Heartbeater {
    publisher: Pub<vm_msgs::Heartbeat>,
    run: RunId,
    sender: Sender,
    cycles: u64,
    last_ns: u64,
    /// The messages this process dropped, sent with every heartbeat: the
    /// process counts into it as it receives.
    pub dropped: Dropped,
}

impl Heartbeater {
    /// A heartbeat publisher for `sender` of run `run`.
    pub fn new(ipc: &Ipc, run: RunId, sender: Sender) -> Result<Self, IpcError> {
        Ok(Self {
            publisher: ipc.publisher(vm_msgs::service::HEARTBEAT)?,
            run,
            sender,
            cycles: 0,
            last_ns: 0,
            dropped: Dropped::default(),
        })
    }

    /// The run this process belongs to.
    pub fn run(&self) -> RunId {
        self.run
    }

    /// Cycles counted so far.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// Counts one handled cycle.
    #[inline]
    pub fn cycle(&mut self) {
        self.cycles += 1;
    }

    /// Sends a heartbeat: the last tick handled and its work time.
    pub fn beat(&mut self, seq: u64, execution_ns: u64) {
        let now = now_ns();
        self.last_ns = now;
        let hb = vm_msgs::Heartbeat {
            header: vm_msgs::Header::new(self.run, self.sender, seq, now),
            execution_ns,
            cycles: self.cycles,
            dropped: self.dropped,
        };
        send(&self.publisher, hb);
    }

    /// Sends a plain heartbeat if none went out for `every_ns`.
    pub fn keep_alive(&mut self, seq: u64, every_ns: u64) {
        if now_ns().saturating_sub(self.last_ns) >= every_ns {
            self.beat(seq, 0);
        }
    }
}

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

/// Runs a process's `main` body: prints an error on one line, prefixed by
/// the program's name, and exits 2 for [`BadInput`], 1 otherwise.
pub fn run_main(program: &str, body: impl FnOnce() -> anyhow::Result<()>) -> ! {
    match body() {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            eprintln!("{program}: error: {msg}");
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
/// period for a run with the environment variable [`ENV_PERIOD_US`].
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
    Ok(group)
}

/// Environment variable overriding `group.period_us` for a run.
pub const ENV_PERIOD_US: &str = "VM_PERIOD_US";

/// Logging to stderr, filtered by `RUST_LOG` (default: info).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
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

/// Whether this process may use `SCHED_FIFO` at `priority` (tried on a
/// short-lived thread, so the caller's own policy is unchanged).
pub fn realtime_allowed(priority: i32) -> bool {
    std::thread::spawn(move || {
        let p = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: plain syscall on the calling thread (0 = self).
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) == 0 }
    })
    .join()
    .unwrap_or(false)
}

/// Environment variable with the `SCHED_FIFO` priority the members should
/// run their cycle at (absent or 0: normal scheduling).
pub const ENV_RT_PRIORITY: &str = "VM_RT_PRIORITY";

/// Switches the calling thread to `SCHED_FIFO` at the priority the
/// supervisor handed down, if any and if allowed: called by each member
/// just before its cycle loop, so that start-up work (ray casting the
/// scene, loading maps) does not hold a core against the running members.
/// Returns whether it now runs real-time.
pub fn enter_realtime() -> bool {
    let prio: i32 = std::env::var(ENV_RT_PRIORITY)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    if prio <= 0 {
        return false;
    }
    let p = libc::sched_param {
        sched_priority: prio,
    };
    // SAFETY: plain syscall on the calling thread.
    // Reset on fork: threads started later (a planner) run normally.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK, &p) == 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A node on a prefix and root of its own; the files go with `done`.
    fn node(tag: &str) -> (Ipc, String, String) {
        let prefix = format!("vmipc{}{tag}_", std::process::id());
        let root = std::env::temp_dir()
            .join(&prefix)
            .to_string_lossy()
            .to_string();
        let config = run_config(&prefix, Some(&root)).expect("config");
        (
            Ipc::with_config("test", &config).expect("node"),
            prefix,
            root,
        )
    }

    fn elapsed_us(f: impl FnOnce() -> bool) -> (bool, u64) {
        let t = now_ns();
        let r = f();
        (r, (now_ns() - t) / 1000)
    }

    #[test]
    fn a_wait_without_events_ends_near_its_deadline_not_milliseconds_later() {
        let (ipc, prefix, root) = node("dl");
        let listener = ipc
            .listener(vm_msgs::service::event::CAMERA_FRAME)
            .expect("listener");
        let mut slept: Vec<u64> = (0..20)
            .map(|_| {
                let (got, us) = elapsed_us(|| wait_event(&listener, Duration::from_micros(300)));
                assert!(!got, "no event was sent");
                us
            })
            .collect();
        slept.sort_unstable();
        drop((listener, ipc));
        remove_run_files(&prefix, Some(&root));
        // Never early; and the median far below the 8 ms that iceoryx2's
        // socket timeout gave on this machine (a generous bound for a busy
        // host).
        assert!(slept[0] >= 300, "woke early: {slept:?}");
        assert!(slept[10] < 3_000, "median {} µs: {slept:?}", slept[10]);
    }

    #[test]
    fn only_the_runs_own_samples_from_the_expected_sender_are_taken() {
        let (ipc, prefix, root) = node("run");
        let sub = ipc
            .subscriber::<vm_msgs::SceneGoal>(vm_msgs::service::SCENE_GOAL)
            .expect("subscriber");
        let ours = ipc
            .publisher::<vm_msgs::SceneGoal>(vm_msgs::service::SCENE_GOAL)
            .expect("publisher");
        let stray = ipc
            .publisher::<vm_msgs::SceneGoal>(vm_msgs::service::SCENE_GOAL)
            .expect("a second publisher");
        let run = RunId(0xabc);
        let goal = |run: RunId, from: Sender, id: u64| vm_msgs::SceneGoal {
            header: vm_msgs::Header::new(run, from, id, now_ns()),
            goal_m: [0.1, 0.2, 0.3],
            goal_id: id,
        };
        // The real one first, then strays published after it, so a plain
        // "newest sample" would return a stray.
        assert!(send(&ours, goal(run, Sender::Supervisor, 1)));
        assert!(send(&stray, goal(RunId(0xdef), Sender::Supervisor, 2)));
        assert!(send(&stray, goal(run, Sender::Camera1, 3)));
        let mut dropped = Dropped::default();
        let got = latest_from(&sub, run, Sender::Supervisor, &mut dropped);
        let none = latest_from(&sub, run, Sender::Supervisor, &mut dropped);
        drop((sub, ours, stray, ipc));
        remove_run_files(&prefix, Some(&root));
        assert_eq!(got.map(|g| g.goal_id), Some(1));
        assert_eq!(none, None, "drained");
        assert_eq!(
            dropped,
            Dropped {
                other_run: 1,
                wrong_sender: 1,
                malformed: 0
            }
        );
    }

    #[test]
    fn a_member_without_a_run_id_refuses_unless_standalone() {
        // The only test in this binary that touches VM_RUN_ID.
        std::env::remove_var(ENV_RUN_ID);
        let e = member_run_id("servo_sim", false).unwrap_err().0;
        assert!(e.contains("--standalone") && e.contains(ENV_RUN_ID), "{e}");
        assert_eq!(member_run_id("servo_sim", true).unwrap(), RunId::STANDALONE);
        let r = draw_run_id();
        assert_ne!(r, RunId::STANDALONE);
        assert_eq!(parse_run_id(&r.to_string()).unwrap(), r);
        assert!(parse_run_id("xyz").is_err());
    }

    #[test]
    fn a_pending_event_ends_the_wait_at_once_and_is_taken() {
        let (ipc, prefix, root) = node("ev");
        let listener = ipc
            .listener(vm_msgs::service::event::CAMERA_FRAME)
            .expect("listener");
        let notifier = ipc
            .notifier(vm_msgs::service::event::CAMERA_FRAME)
            .expect("notifier");
        notifier
            .notify_with_custom_event_id(camera_event(2))
            .expect("notify");
        let (got, us) = elapsed_us(|| wait_event(&listener, Duration::from_secs(5)));
        let (again, _) = elapsed_us(|| wait_event(&listener, Duration::from_micros(200)));
        let (until_past, _) = elapsed_us(|| wait_event_until(&listener, now_ns() - 1));
        drop((notifier, listener, ipc));
        remove_run_files(&prefix, Some(&root));
        assert!(got, "the pending event was not seen");
        assert!(us < 1_000_000, "took {us} µs");
        assert!(!again, "the event was not taken by the first wait");
        assert!(!until_past, "a deadline in the past waits for nothing");
    }
}
