//! Stop requests: SIGINT, SIGTERM, SIGHUP and SIGQUIT (every signal that ends a run) set a
//! flag that every wait loop checks, and remember which signal it was.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

/// The signals that ask a process of a run to stop cleanly.
pub const STOP_SIGNALS: [i32; 4] = [
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
    signal_hook::consts::SIGQUIT,
];

/// The flag's value after [`request`] (no signal): larger than any signal number.
const REQUESTED: usize = usize::MAX;

fn flag() -> &'static Arc<AtomicUsize> {
    static FLAG: OnceLock<Arc<AtomicUsize>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicUsize::new(0));
        for sig in STOP_SIGNALS {
            // Registration only fails for forbidden signals (SIGKILL, SIGSTOP, ...); these
            // are allowed. The handler only stores the signal's number (async-signal-safe).
            let _ = signal_hook::flag::register_usize(sig, Arc::clone(&flag), sig as usize);
        }
        flag
    })
}

/// Installs the handlers of [`STOP_SIGNALS`] (idempotent).
pub fn install() {
    let _ = flag();
}

/// True once a stop signal arrived (or [`request`] was called).
pub fn requested() -> bool {
    flag().load(Ordering::Relaxed) != 0
}

/// The last stop signal that arrived, if a signal (not [`request`]) asked to stop.
pub fn signal() -> Option<i32> {
    match flag().load(Ordering::Relaxed) {
        0 | REQUESTED => None,
        s => i32::try_from(s).ok(),
    }
}

/// Asks this process to stop, as a signal would.
pub fn request() {
    flag().store(REQUESTED, Ordering::Relaxed);
}

/// The name of a stop signal (`SIGHUP`, ...), or `signal N`.
pub fn signal_name(sig: i32) -> String {
    match sig {
        signal_hook::consts::SIGINT => "SIGINT".into(),
        signal_hook::consts::SIGTERM => "SIGTERM".into(),
        signal_hook::consts::SIGHUP => "SIGHUP".into(),
        signal_hook::consts::SIGQUIT => "SIGQUIT".into(),
        s => format!("signal {s}"),
    }
}
