//! CPU and memory of the process, from /proc, for the run report and the benchmarks.

use std::path::Path;

/// CPU and memory of this process, from /proc (zeros where it cannot be read).
#[derive(Clone, Copy, Debug, Default)]
pub struct ProcessUsage {
    pub cpu_s: f64,
    pub this_thread_cpu_s: f64,
    pub rss_mb: f64,
    pub peak_rss_mb: f64,
}

impl ProcessUsage {
    pub fn now() -> Self {
        // schedstat's first field: ns on the CPU
        let on_cpu_s = |path: &Path| {
            std::fs::read_to_string(path)
                .ok()
                .and_then(|t| t.split_whitespace().next()?.parse::<f64>().ok())
                .map_or(0.0, |ns| ns * 1e-9)
        };
        // utime and stime (fields 14 and 15, after the parenthesised name) count the threads
        // that have ended too; in USER_HZ, 100 on Linux
        let cpu_s = std::fs::read_to_string("/proc/self/stat")
            .ok()
            .and_then(|t| {
                let rest = t.rsplit_once(')')?.1;
                let f: Vec<&str> = rest.split_whitespace().collect();
                let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
                Some(ticks / 100.0)
            })
            .unwrap_or(0.0);
        let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        let kb = |key: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
                .unwrap_or(0.0)
        };
        Self {
            cpu_s,
            this_thread_cpu_s: on_cpu_s(Path::new("/proc/thread-self/schedstat")),
            rss_mb: kb("VmRSS:") / 1024.0,
            peak_rss_mb: kb("VmHWM:") / 1024.0,
        }
    }
}
