fn main() {
    restore_sigpipe();
    std::process::exit(lfdpipe::cli::main());
}

/// Rust ignores SIGPIPE, so `lfdpipe inspect … | head` would fail with a write error; a
/// command-line tool should end quietly when its reader goes away, as `cat` does.
#[cfg(unix)]
fn restore_sigpipe() {
    // SAFETY: called first thing in main, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn restore_sigpipe() {}
