//! The run's iceoryx2 node and its ports, with one set of service settings
//! per message so that every opener agrees, and the run-scoped receive.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use vm_msgs::{Dropped, Message, RunId, Sender};

/// Environment variable with the iceoryx2 file prefix of the run.
pub const ENV_PREFIX: &str = "VM_IPC_PREFIX";
/// Environment variable with the iceoryx2 root path of the run.
pub const ENV_ROOT: &str = "VM_IPC_ROOT";
/// Default prefix when the environment names none.
pub const DEFAULT_PREFIX: &str = "vm_";

/// A publisher of message `T` (of a node of service type `S`).
pub type Pub<T, S = ipc::Service> = Publisher<S, T, ()>;
/// A subscriber of message `T`.
pub type Sub<T, S = ipc::Service> = Subscriber<S, T, ()>;
/// A sample of message `T` loaned from a [`Pub`], written, not yet sent.
pub type Loaned<T, S = ipc::Service> = iceoryx2::sample_mut::SampleMut<S, T, ()>;
/// An event notifier.
pub type Notify<S = ipc::Service> = Notifier<S>;
/// An event listener.
pub type Listen<S = ipc::Service> = Listener<S>;
/// A node whose ports may move between threads and be shared (iceoryx2's
/// `ipc_threadsafe`: the same services, each port behind a mutex): for a
/// port used from a library's callback, on a thread that is not ours.
pub type SharedIpc = Ipc<ipc_threadsafe::Service>;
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
    /// Samples a cycle subscriber holds per publisher (the oldest is
    /// overwritten).
    pub buffer: usize,
    /// Samples a recording subscriber holds ([`Ipc::deep_subscriber`]): the
    /// service's largest buffer, which sizes each publisher's pool.
    pub deep: usize,
    /// Publishers the service admits (a restarted process needs a second slot
    /// until the dead one is cleaned up).
    pub publishers: usize,
    /// Subscribers the service admits.
    pub subscribers: usize,
}

impl Qos {
    /// The cycle path: the latest sample or two; a recorder keeps 64 cycles
    /// (64 ms at 1 kHz) between its drains.
    pub const CYCLE: Self = Self {
        buffer: 2,
        deep: 64,
        publishers: 4,
        subscribers: 8,
    };
    /// Camera frames: the tracker, the controller's planner, a recorder and
    /// one viewer; each camera's pool of 256 KiB samples stays at about 8 MB.
    pub const FRAME: Self = Self {
        buffer: 2,
        deep: 4,
        publishers: 2,
        subscribers: 5,
    };
    /// Obstacle views: three at once (one a camera) when a controller on
    /// another host asks for frames.
    pub const VIEW: Self = Self {
        buffer: 4,
        deep: 8,
        publishers: 2,
        subscribers: 4,
    };
    /// Reports and heartbeats the supervisor drains every few milliseconds.
    pub const REPORT: Self = Self {
        buffer: 1024,
        deep: 1024,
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
        OBSTACLE_VIEW => Qos::VIEW,
        _ => Qos::CYCLE,
    }
}

/// A process's iceoryx2 node, with the run's prefix and root path.
pub struct Ipc<S: iceoryx2::service::Service = ipc::Service> {
    node: Node<S>,
}

fn make_node<S: iceoryx2::service::Service>(
    name: &str,
    config: &Config,
) -> Result<Node<S>, IpcError> {
    let node_name = NodeName::new(name)
        .map_err(|e| IpcError::Name(format!("bad node name {name:?}: {e:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        // Termination is ours to handle (see `Termination`).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(ice("create node"))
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
        Ok(Self {
            node: make_node(name, config)?,
        })
    }
}

impl SharedIpc {
    /// The thread-safe node `name` of this process, configured from the
    /// environment.
    pub fn shared_from_env(name: &str) -> Result<Self, IpcError> {
        Ok(Self {
            node: make_node(name, &env_config()?)?,
        })
    }
}

impl<S: iceoryx2::service::Service> Ipc<S> {
    /// The node.
    pub fn node(&self) -> &Node<S> {
        &self.node
    }

    fn service_name(name: &str) -> Result<ServiceName, IpcError> {
        ServiceName::new(name).map_err(|e| IpcError::Name(format!("bad service {name:?}: {e:?}")))
    }

    fn pubsub<T: Copy + core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>, IpcError>
    {
        let q = qos_of(name);
        self.node
            .service_builder(&Self::service_name(name)?)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(q.deep)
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
    ) -> Result<Pub<T, S>, IpcError> {
        self.pubsub::<T>(name)?
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(ice(name))
    }

    /// A subscriber on service `name` (the cycle's buffer, [`Qos::buffer`]).
    pub fn subscriber<T: Copy + core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
    ) -> Result<Sub<T, S>, IpcError> {
        self.subscriber_holding(name, qos_of(name).buffer)
    }

    /// A subscriber on service `name` that holds the service's largest
    /// buffer ([`Qos::deep`]), for a recorder that drains it every few
    /// milliseconds and must not miss a sample in between.
    pub fn deep_subscriber<T: Copy + core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
    ) -> Result<Sub<T, S>, IpcError> {
        self.subscriber_holding(name, qos_of(name).deep)
    }

    /// A subscriber on service `name` that holds `buffer` samples (at
    /// most the service's largest, [`Qos::deep`]).
    pub fn subscriber_holding<T: Copy + core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
        buffer: usize,
    ) -> Result<Sub<T, S>, IpcError> {
        self.pubsub::<T>(name)?
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, qos_of(name).deep))
            .create()
            .map_err(ice(name))
    }

    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, IpcError> {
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
    pub fn notifier(&self, name: &str) -> Result<Notify<S>, IpcError> {
        self.event(name)?
            .notifier_builder()
            .create()
            .map_err(ice(name))
    }

    /// A listener on event service `name`.
    pub fn listener(&self, name: &str) -> Result<Listen<S>, IpcError> {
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
    each_from(sub, run, from, dropped, |v, _| last = Some(v));
    last
}

/// Every sample waiting, oldest first, handed to `each` (with `dropped`,
/// to count one it refuses) if it is from `from` of run `run`; the others
/// are dropped and counted in `dropped`.
pub fn each_from<T: Message>(
    sub: &Sub<T>,
    run: RunId,
    from: Sender,
    dropped: &mut Dropped,
    mut each: impl FnMut(T, &mut Dropped),
) {
    while let Ok(Some(s)) = sub.receive() {
        match s.payload().header().check_origin(run, from) {
            Ok(()) => each(*s.payload(), dropped),
            Err(why) => dropped.foreign(why),
        }
    }
}

/// Publishes one value (a copy into a loaned sample).
pub fn send<T: Copy + core::fmt::Debug + ZeroCopySend, S: iceoryx2::service::Service>(
    p: &Pub<T, S>,
    value: T,
) -> bool {
    match p.loan_uninit() {
        Ok(s) => s.write_payload(value).send().is_ok(),
        Err(_) => false,
    }
}

/// Environment variable with the path of the run's iceoryx2 config file
/// ([`write_config_file`]), which every member loads as iceoryx2's global
/// config ([`load_config_file`]).
pub const ENV_IOX2_CONFIG: &str = "VM_IOX2_CONFIG";

/// Writes the run's iceoryx2 config (its prefix and root) as the TOML file
/// iceoryx2 reads, at `dir/config/iceoryx2.toml`: the file iceoryx2's own
/// tools load when started in `dir` (`cd dir && iox2 node list`). Returns
/// the file's path.
pub fn write_config_file(
    dir: &std::path::Path,
    prefix: &str,
    root: Option<&str>,
) -> std::io::Result<std::path::PathBuf> {
    let config = dir.join("config");
    std::fs::create_dir_all(&config)?;
    let path = config.join("iceoryx2.toml");
    let quote = |s: &str| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""));
    let mut text = format!(
        "# The iceoryx2 config of a visuomotor run (written by the supervisor).\n[global]\nprefix = {}\n",
        quote(prefix)
    );
    if let Some(r) = root {
        let r = if r.ends_with('/') {
            r.to_string()
        } else {
            format!("{r}/")
        };
        text += &format!("root-path = {}\n", quote(&r));
    }
    std::fs::write(&path, text)?;
    Ok(path)
}

/// Loads the file named by [`ENV_IOX2_CONFIG`], if set, as iceoryx2's
/// global config, before anything asks for it: iceoryx2 then finds its
/// config instead of warning that it uses defaults. Every port is opened
/// with the run's explicit config ([`run_config`]) either way.
pub fn load_config_file() {
    let Ok(p) = std::env::var(ENV_IOX2_CONFIG) else {
        return;
    };
    if let Ok(path) = iceoryx2::prelude::FilePath::new(p.as_bytes()) {
        let _ = Config::setup_global_config_from_file(&path);
    }
}
