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
//! - the run id ([`ENV_RUN_ID`], [`draw_run_id`]) and [`latest_from`],
//!   which takes only the run's own messages from the expected sender and
//!   counts the rest;
//! - the [`Heartbeater`];
//! - [`cleanup_dead_nodes`] and [`remove_run_files`] for the supervisor and
//!   tests.
//!
//! No command line, config or logging set-up: that is `vm-node`'s, so this
//! crate drags nothing in. Nothing here allocates after set-up.
#![deny(missing_docs)]

mod heartbeat;
mod ports;
mod process;
mod run;
mod wait;

pub use heartbeat::Heartbeater;
pub use ports::{
    camera_event, each_from, env_config, latest_from, load_config_file, qos_of, run_config, send,
    write_config_file, IceoryxConfig, Ipc, IpcError, Listen, Loaned, Notify, Pub, Qos, SharedIpc,
    Sub, DEFAULT_PREFIX, ENV_IOX2_CONFIG, ENV_PREFIX, ENV_ROOT,
};
pub use process::{
    child_pre_exec, cpus_allowed, enter_cycle_cpu, enter_realtime, enter_realtime_inherited,
    exact_timers, keep_freed_memory, pin_to, realtime_allowed, ParentWatch, Termination,
    ENV_CYCLE_CPU, ENV_RT_PRIORITY,
};
pub use run::{
    alive_nodes, cleanup_dead_nodes, draw_run_id, parse_run_id, remove_global_segment,
    remove_run_files, shm_files, ENV_PERIOD_US, ENV_RENDER_AHEAD, ENV_RUN_ID,
};
pub use wait::{
    from_the_future, now_ns, sleep_until_ns, wait_event, wait_event_until, FUTURE_SLACK_NS,
};

#[cfg(test)]
mod tests {
    use super::*;
    use core::time::Duration;
    use vm_msgs::{Dropped, RunId, Sender};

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
    fn run_ids_are_drawn_fresh_and_parse_back() {
        let r = draw_run_id();
        assert_ne!(r, RunId::STANDALONE);
        assert_ne!(r, draw_run_id());
        assert_eq!(parse_run_id(&r.to_string()).unwrap(), r);
        assert!(parse_run_id("xyz").unwrap_err().contains(ENV_RUN_ID));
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
