//! The real-time loop: a fixed-period scheduler with deadline accounting, and the optional
//! `SCHED_FIFO` priority and `mlockall` of a control process.
//!
//! Period k's deadline is `start + k · period` on the monotonic clock, a fixed grid: a late
//! period does not shift the ones after it. [`Scheduler::wait`] sleeps until shortly before the
//! deadline and spins the rest (the kernel's sleep overshoots by tens of µs), then records the
//! wake-up's lateness (the jitter). A period whose work ends after its deadline is a missed
//! deadline: it is counted and the loop goes on at once, so the plant's time never runs ahead
//! of the wall clock.

use std::time::{Duration, Instant};

/// How long before a deadline the scheduler stops sleeping and spins, s.
pub const SPIN: f64 = 200e-6;

/// A fixed-period scheduler.
#[derive(Debug, Clone)]
pub struct Scheduler {
    period: Duration,
    start: Instant,
    next: u64,
    lateness: Vec<f64>,
    missed: u64,
}

/// What a scheduler measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Period, s.
    pub period: f64,
    /// Periods waited for.
    pub periods: u64,
    /// Periods whose work ended after their deadline.
    pub missed: u64,
    /// Lateness of the wake-ups after their deadlines, s: median.
    pub p50: f64,
    /// 99th percentile, s.
    pub p99: f64,
    /// 99.9th percentile, s.
    pub p999: f64,
    /// Largest, s.
    pub max: f64,
}

impl Scheduler {
    /// A scheduler whose period 0 starts now.
    pub fn new(period: f64) -> Self {
        Scheduler {
            period: Duration::from_secs_f64(period),
            start: Instant::now(),
            next: 0,
            lateness: Vec::new(),
            missed: 0,
        }
    }

    /// Waits for the next period's deadline; returns its lateness, s (0 when missed: the
    /// work already ran past it).
    pub fn wait(&mut self) -> f64 {
        self.next += 1;
        let deadline = self.start + self.period * self.next as u32;
        let now = Instant::now();
        if now >= deadline {
            self.missed += 1;
            self.lateness.push((now - deadline).as_secs_f64());
            return 0.0;
        }
        let spin = Duration::from_secs_f64(SPIN);
        if deadline - now > spin {
            std::thread::sleep(deadline - now - spin);
        }
        while Instant::now() < deadline {
            std::hint::spin_loop();
        }
        let late = (Instant::now() - deadline).as_secs_f64();
        self.lateness.push(late);
        late
    }

    /// Seconds since period 0 started.
    pub fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Periods whose work ended after their deadline, so far.
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// The measured lateness distribution.
    pub fn timing(&self) -> Timing {
        let mut v = self.lateness.clone();
        v.sort_by(f64::total_cmp);
        Timing {
            period: self.period.as_secs_f64(),
            periods: self.next,
            missed: self.missed,
            p50: quantile(&v, 0.5),
            p99: quantile(&v, 0.99),
            p999: quantile(&v, 0.999),
            max: v.last().copied().unwrap_or(0.0),
        }
    }
}

/// The `q` quantile of sorted values (nearest rank), 0 when empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// What [`prepare`] could and could not do, in words.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Prepared {
    /// One line per request: done, or not permitted and why.
    pub notes: Vec<String>,
}

/// Asks for `SCHED_FIFO` at `priority` (1-99), for `mlockall` and for this thread (and the
/// threads it starts later) to run on CPU `cpu`, each only when requested; what the kernel
/// refuses (no `CAP_SYS_NICE`, `RLIMIT_MEMLOCK`, a CPU outside the set) is said, not fatal.
pub fn prepare(fifo: Option<i32>, lock_memory: bool, cpu: Option<usize>) -> Prepared {
    let mut notes = Vec::new();
    if let Some(c) = cpu {
        // SAFETY: a zeroed cpu_set_t with one bit set, passed by pointer with its size.
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if c < libc::CPU_SETSIZE as usize {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        notes.push(if rc == 0 {
            format!("pinned to CPU {c}")
        } else {
            format!(
                "pinning to CPU {c}: refused ({}); running where the kernel places it",
                std::io::Error::last_os_error()
            )
        });
    }
    if let Some(priority) = fifo {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: sched_setscheduler reads `param` only; pid 0 is this thread.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        notes.push(if rc == 0 {
            format!("SCHED_FIFO at priority {priority}: granted")
        } else {
            format!(
                "SCHED_FIFO at priority {priority}: not permitted ({}); running at normal priority",
                std::io::Error::last_os_error()
            )
        });
    }
    if lock_memory {
        // SAFETY: mlockall takes flags only.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        notes.push(if rc == 0 {
            "mlockall: memory locked".into()
        } else {
            format!(
                "mlockall: not permitted ({}); pages may be swapped",
                std::io::Error::last_os_error()
            )
        });
    }
    Prepared { notes }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=1000).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 500.0);
        assert_eq!(quantile(&v, 0.99), 990.0);
        assert_eq!(quantile(&v, 0.999), 999.0);
        assert_eq!(quantile(&v, 1.0), 1000.0);
        assert_eq!(quantile(&[], 0.5), 0.0);
    }

    #[test]
    fn the_grid_does_not_drift_and_overruns_are_counted() {
        let mut s = Scheduler::new(2e-3);
        for _ in 0..20 {
            s.wait();
        }
        // 20 periods of 2 ms: the 20th deadline is at 40 ms, whatever each wake-up's lateness
        assert!(s.elapsed() >= 0.040, "{}", s.elapsed());
        std::thread::sleep(Duration::from_millis(7));
        s.wait();
        let t = s.timing();
        assert_eq!(t.periods, 21);
        assert!(t.missed >= 1, "{t:?}");
        assert!(t.max >= 0.004, "{t:?}");
    }
}
