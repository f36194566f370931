//! Ctrl-C (SIGINT) for the long commands (`run`, `ingest`): a process-wide flag that the
//! handler sets and the work polls, so that a command stops at a point where it can leave
//! nothing half-written, say what it stopped, and exit with 130.
//!
//! [`install`] once, early in the command; [`interrupted`] wherever the work can stop. The
//! handler fires once: a second Ctrl-C ends the process at once, as it would without lfdpipe's
//! handler. Commands that do not install it end on Ctrl-C as any program does.

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Whether Ctrl-C (SIGINT) has arrived since [`install`].
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

#[cfg(unix)]
extern "C" fn on_sigint(_: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Set the flag on SIGINT instead of ending the process. Idempotent. A SIGINT that was
/// ignored when lfdpipe started (a background job of a script, `nohup`) stays ignored.
#[cfg(unix)]
pub fn install() {
    // SAFETY: sigaction(2) with a null new action only reads the current one into `old`;
    // `sa` is zeroed and then filled as sigaction(2) expects; the handler only stores to an
    // atomic, which is async-signal-safe. SA_RESETHAND makes a second SIGINT end the process;
    // SA_RESTART restarts the system calls the first one interrupts.
    unsafe {
        let mut old: libc::sigaction = std::mem::zeroed();
        if libc::sigaction(libc::SIGINT, std::ptr::null(), &mut old) == 0 && old.sa_sigaction == libc::SIG_IGN {
            return;
        }
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_sigint as extern "C" fn(libc::c_int) as libc::sighandler_t;
        sa.sa_flags = libc::SA_RESETHAND | libc::SA_RESTART;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(libc::SIGINT, &sa, std::ptr::null_mut());
    }
}

/// Without Unix signals there is nothing to install: Ctrl-C ends the process.
#[cfg(not(unix))]
pub fn install() {}

#[cfg(test)]
mod tests {
    #[test]
    fn the_flag_is_down_until_a_signal_comes() {
        assert!(!super::interrupted());
    }
}
