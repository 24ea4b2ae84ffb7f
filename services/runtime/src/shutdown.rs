//! Stop requests: SIGINT and SIGTERM set a flag that every wait loop checks.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

fn flag() -> &'static Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // Registration only fails for forbidden signals; these two are allowed.
            let _ = signal_hook::flag::register(sig, Arc::clone(&flag));
        }
        flag
    })
}

/// Installs the SIGINT/SIGTERM handlers (idempotent).
pub fn install() {
    let _ = flag();
}

/// True once SIGINT or SIGTERM arrived (or [`request`] was called).
pub fn requested() -> bool {
    flag().load(Ordering::Relaxed)
}

/// Asks this process to stop, as a signal would.
pub fn request() {
    flag().store(true, Ordering::Relaxed);
}
