//! Timing helpers shared by rover-fw's benches: the thread's CPU clock (the
//! machine may be shared), percentiles, one summary line per figure, and the load
//! average to print beside them.

use std::hint::black_box;
use std::time::Duration;

use nix::time::{ClockId, clock_gettime};

/// CPU time of this thread: what a figure costs on one core, whatever else runs.
pub fn cpu_now() -> Duration {
    let t =
        clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID).expect("the thread CPU clock is readable");
    Duration::new(t.tv_sec() as u64, t.tv_nsec() as u32)
}

/// Runs `f`, returning its result and the CPU milliseconds it took.
pub fn cpu_ms<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = cpu_now();
    let out = black_box(f());
    (out, (cpu_now() - t).as_secs_f64() * 1e3)
}

/// Sorted durations' percentile, milliseconds.
pub fn pct(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// Prints one line of p50, p99 and max for `ms`, and returns p50 and p99.
pub fn summary(name: &str, mut ms: Vec<f64>) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    let (p50, p99) = (pct(&ms, 0.5), pct(&ms, 0.99));
    println!(
        "{name:<40} p50 {p50:8.3} ms   p99 {p99:8.3} ms   max {:8.3} ms   (n = {})",
        ms[ms.len() - 1],
        ms.len()
    );
    (p50, p99)
}

/// The 1, 5 and 15 minute load averages, for the record beside the figures.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}
