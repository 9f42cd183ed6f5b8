//! Timing of batches of solves, one by one and side by side: the shared
//! code behind `cargo bench -p trajopt` and `volley bench`.

use crate::ipopt::IpoptSettings;
use crate::optimize::optimize;
use crate::problem::{CollocationSettings, Impact, Task};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// One solve of a batch.
#[derive(Debug, Clone)]
pub struct Job {
    /// The task.
    pub task: Task,
    /// Its impacts.
    pub impacts: Vec<Impact>,
    /// Its collocation settings.
    pub settings: CollocationSettings,
}

/// Solves every job of `jobs` on `threads` threads (1: one after another),
/// each thread taking the next unsolved job; returns the wall time, s, and
/// how many jobs solved.
pub fn solve_batch(jobs: &[Job], ipopt: &IpoptSettings, threads: usize) -> (f64, usize) {
    let next = AtomicUsize::new(0);
    let solved = AtomicUsize::new(0);
    let started = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(k) else { break };
                if optimize(&job.task, &job.impacts, &job.settings, ipopt, None)
                    .is_ok_and(|o| o.solved())
                {
                    solved.fetch_add(1, Ordering::Relaxed);
                }
            });
        }
    });
    (started.elapsed().as_secs_f64(), solved.into_inner())
}
