//! The heartbeat every process sends the supervisor.

use crate::ports::{send, Ipc, IpcError, Pub};
use crate::wait::now_ns;
use vm_msgs::{Dropped, RunId, Sender};

/// Publishes a process's [`vm_msgs::Heartbeat`]s.
pub struct Heartbeater {
    publisher: Pub<vm_msgs::Heartbeat>,
    run: RunId,
    sender: Sender,
    cycles: u64,
    last_ns: u64,
    last_seq: u64,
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
            last_seq: 0,
            dropped: Dropped::default(),
        })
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
        self.last_seq = seq;
        let hb = vm_msgs::Heartbeat {
            header: vm_msgs::Header::new(self.run, self.sender, seq, now),
            execution_ns,
            cycles: self.cycles,
            dropped: self.dropped,
        };
        send(&self.publisher, hb);
    }

    /// Sends a plain heartbeat (the last tick handled again) if none went
    /// out for `every_ns`.
    pub fn keep_alive(&mut self, every_ns: u64) {
        if now_ns().saturating_sub(self.last_ns) >= every_ns {
            self.beat(self.last_seq, 0);
        }
    }
}
