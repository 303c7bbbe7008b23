//! Standard output and standard error as a careful Unix tool uses them: a full or failing
//! stream is an error (exit 1, with a message where one can still be written), a closed
//! pipe (`hdrtm ... --json | head`) ends the process quietly, and nothing panics.

use std::io::{ErrorKind, Write};

/// Exit status after a closed pipe: 128 + SIGPIPE, what a shell reports for a program the
/// signal ended (Rust ignores SIGPIPE, so the write fails with EPIPE instead).
pub const BROKEN_PIPE_EXIT: i32 = 141;

/// Prints a diagnostic on standard error, ignoring a failure to do so (there is nowhere left
/// to report it; the exit status still says what happened).
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// Writes `text` to standard output and flushes it. A closed pipe removes this process's
/// temporary outputs and exits quietly with [`BROKEN_PIPE_EXIT`]; any other failure is an
/// `Err` message for the caller to report (exit status 1).
pub fn out(text: &str) -> Result<(), String> {
    let mut o = std::io::stdout().lock();
    match o.write_all(text.as_bytes()).and_then(|()| o.flush()) {
        Ok(()) => Ok(()),
        Err(e) => Err(failure("standard output", &e)),
    }
}

/// Writes `text` to standard error: for output the user asked for there (`--print-params`),
/// so that a failure is reported by the exit status.
pub fn err(text: &str) -> Result<(), String> {
    let mut o = std::io::stderr().lock();
    match o.write_all(text.as_bytes()).and_then(|()| o.flush()) {
        Ok(()) => Ok(()),
        Err(e) => Err(failure("standard error", &e)),
    }
}

fn failure(stream: &str, e: &std::io::Error) -> String {
    if e.kind() == ErrorKind::BrokenPipe {
        hdrtm_io::atomic::remove_temporaries_and_exit(BROKEN_PIPE_EXIT);
    }
    format!("cannot write to {stream}: {e}")
}

/// Whether `e` (anywhere in its chain) is a closed pipe on standard output, which
/// [`hdrtm_io::atomic::AtomicFile`] reports when `-o -` is read by a process that quit.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<hdrtm_io::Error>()
            .and_then(hdrtm_io::Error::io_error)
            .or_else(|| {
                c.downcast_ref::<hdrtm_pipeline::Error>()
                    .and_then(hdrtm_pipeline::Error::io_error)
            })
            .or_else(|| c.downcast_ref::<std::io::Error>())
            .is_some_and(|io| io.kind() == ErrorKind::BrokenPipe)
    })
}
