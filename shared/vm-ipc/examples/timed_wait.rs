//! How late does a wait for an event come back when no event comes?
//!
//! Compares iceoryx2's `Listener::timed_wait` (`SO_RCVTIMEO`, counted in
//! jiffies) with [`vm_ipc::wait_event`] (`ppoll`, a high-resolution timer)
//! for timeouts from 50 µs to 2 ms: median, p90 and largest time asleep over
//! 50 waits each. Set `VM_RT_PRIORITY` (for example 10) to run under
//! `SCHED_FIFO` as the group's members do.
//!
//! `cargo run --release -p vm-ipc --example timed_wait`

use std::time::{Duration, Instant};

fn stats(mut v: Vec<u128>) -> String {
    v.sort_unstable();
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    format!(
        "p50 {:>5} µs  p90 {:>5} µs  max {:>5} µs",
        q(0.5),
        q(0.9),
        q(1.0)
    )
}

fn main() -> anyhow::Result<()> {
    let prefix = format!("vmtw{}_", std::process::id());
    let root = std::env::temp_dir().join(&prefix);
    let root_s = root.to_string_lossy().to_string();
    let config = vm_ipc::run_config(&prefix, Some(&root_s))?;
    let result = (|| -> anyhow::Result<()> {
        let ipc = vm_ipc::Ipc::with_config("timed_wait", &config)?;
        let listener = ipc.listener(vm_msgs::service::event::CAMERA_FRAME)?;
        let rt = vm_ipc::enter_realtime();
        println!("SCHED_FIFO: {rt}");
        for us in [50u64, 200, 500, 900, 2000] {
            let timeout = Duration::from_micros(us);
            let mut ice = Vec::new();
            let mut ours = Vec::new();
            for _ in 0..50 {
                let t = Instant::now();
                let _ = listener.timed_wait(|_| {}, timeout);
                ice.push(t.elapsed().as_micros());
                let t = Instant::now();
                vm_ipc::wait_event(&listener, timeout);
                ours.push(t.elapsed().as_micros());
            }
            println!("timeout {us:>4} µs   iceoryx2 timed_wait: {}", stats(ice));
            println!("                  vm_ipc::wait_event:  {}", stats(ours));
        }
        Ok(())
    })();
    vm_ipc::remove_run_files(&prefix, Some(&root_s));
    result
}
