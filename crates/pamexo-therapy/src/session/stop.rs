//! What can end a session from outside its loop ([`StopSource`]): a signal flag, the console's
//! emergency stop and its operator watch.

use super::*;

/// A stop from outside a session's loop: why, in the log's words.
#[derive(Debug, Clone, PartialEq)]
pub struct Stop {
    /// The supervisor event it trips with.
    pub kind: crate::supervisor::EventKind,
    /// A short name for the log (`SIGINT`, `operator_stop`, `operator_lost`).
    pub name: String,
    /// The cause in words.
    pub cause: String,
}

/// What can end a session from outside its loop; asked once per period, before the
/// supervisor's step, so a stop trips within one period.
pub trait StopSource {
    /// The stop to make now, if any.
    fn stop(&self) -> Option<Stop>;
}

/// A signal flag: 0 until a handler stores the signal's number.
impl StopSource for AtomicUsize {
    fn stop(&self) -> Option<Stop> {
        match self.load(Ordering::SeqCst) {
            0 => None,
            sig => {
                let name = signal_name(sig);
                Some(Stop {
                    kind: crate::supervisor::EventKind::Interrupted,
                    cause: format!("{name} received: safe state commanded"),
                    name,
                })
            }
        }
    }
}

/// The name of signal `n` (what a stop flag holds).
pub fn signal_name(n: usize) -> String {
    match n {
        1 => "SIGHUP".into(),
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}
