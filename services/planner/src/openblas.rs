//! The thread count of the system OpenBLAS that clarabel's PSD cone calls for LAPACK.
//!
//! The planner's conic fallback solves 6 x 6 problems: OpenBLAS's worker threads gain nothing
//! there, and between calls they spin (`sched_yield`) on the cores the rest of the pipeline
//! needs. OpenBLAS reads `OPENBLAS_NUM_THREADS` when the library is loaded, before `main`, and
//! starts its workers then; each spins for its timeout (about 0.1 s of a core) before it
//! sleeps. A process that was not started with that variable asks for one thread at run time
//! and stops the workers.

use std::ffi::c_int;

extern "C" {
    /// OpenBLAS's own setter of its thread count (exported by every OpenBLAS build).
    fn openblas_set_num_threads(num_threads: c_int);
    /// OpenBLAS's thread count now.
    fn openblas_get_num_threads() -> c_int;
    /// Stops OpenBLAS's worker threads (what its fork handler calls; a later call that needs
    /// workers starts them again).
    fn blas_thread_shutdown_() -> c_int;
}

/// Makes OpenBLAS compute on the calling thread only and stops its workers, unless
/// `OPENBLAS_NUM_THREADS` is set (then the user's choice stands). Call it first thing in
/// `main`, before any thread makes a BLAS call. Returns the thread count OpenBLAS now uses.
pub fn one_thread_unless_set() -> usize {
    if std::env::var_os("OPENBLAS_NUM_THREADS").is_none() {
        // SAFETY: OpenBLAS's setter of its global thread count and its own shutdown of idle
        // workers, called before any BLAS work is under way in this process.
        unsafe {
            openblas_set_num_threads(1);
            blas_thread_shutdown_();
        }
    }
    threads()
}

/// The thread count OpenBLAS uses for its next call.
pub fn threads() -> usize {
    // SAFETY: reads OpenBLAS's global thread count.
    let n = unsafe { openblas_get_num_threads() };
    n.max(1) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_thread_is_set_when_the_variable_is_absent() {
        // nextest runs each test in its own process; the variable comes from the caller's
        // environment, and tools/test does not set it.
        let set = std::env::var_os("OPENBLAS_NUM_THREADS").is_some();
        let n = one_thread_unless_set();
        if !set {
            assert_eq!(n, 1, "OpenBLAS kept {n} threads");
        }
        assert!(n >= 1);
    }
}
