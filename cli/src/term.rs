//! Standard output and standard error that never panic.
//!
//! `println!` panics when standard output is closed (`smart5 demo | head -1`) or full
//! (`> /dev/full`), which would end a run before it puts its outputs in place. Everything the CLI
//! prints goes through [`say!`] and [`note!`] instead: a write that fails is remembered, later
//! ones are dropped, and the command carries on to the end of its work. At exit ([`finish`]) a
//! reader that stopped early (a broken pipe) is not an error; any other failure to write standard
//! output is a system failure (exit 1), after the outputs are in place.

use std::io::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

static STDOUT_LOST: AtomicBool = AtomicBool::new(false);
static STDOUT_ERROR: Mutex<Option<std::io::Error>> = Mutex::new(None);
static STDERR_LOST: AtomicBool = AtomicBool::new(false);
static STDOUT_IS_DATA: AtomicBool = AtomicBool::new(false);

/// Standard output carries data (a trace for a pipe) from now on: what the command says goes to
/// standard error instead.
pub fn stdout_is_data() {
    STDOUT_IS_DATA.store(true, Ordering::Relaxed);
}

/// Copy `src` to standard output (the data of [`stdout_is_data`]); a reader that stopped early
/// ends the copy quietly, any other failure is remembered as [`out`]'s are.
pub fn data(mut src: impl std::io::Read) {
    if STDOUT_LOST.load(Ordering::Relaxed) {
        return;
    }
    if let Err(e) = std::io::copy(&mut src, &mut std::io::stdout().lock()) {
        lost_stdout(e);
    }
}

/// Print to standard output (standard error once [`stdout_is_data`]), remembering the first
/// failure.
pub fn out(args: std::fmt::Arguments<'_>) {
    if STDOUT_IS_DATA.load(Ordering::Relaxed) {
        return err(args);
    }
    if STDOUT_LOST.load(Ordering::Relaxed) {
        return;
    }
    if let Err(e) = std::io::stdout().lock().write_fmt(args) {
        lost_stdout(e);
    }
}

/// Note that standard output failed with `e` (the first failure is the one reported).
pub fn lost_stdout(e: std::io::Error) {
    if !STDOUT_LOST.swap(true, Ordering::Relaxed)
        && let Ok(mut g) = STDOUT_ERROR.lock()
    {
        *g = Some(e);
    }
}

/// Print to standard error; a closed standard error loses the message, never the run.
pub fn err(args: std::fmt::Arguments<'_>) {
    if STDERR_LOST.load(Ordering::Relaxed) {
        return;
    }
    if std::io::stderr().lock().write_fmt(args).is_err() {
        STDERR_LOST.store(true, Ordering::Relaxed);
    }
}

/// A warning on standard error.
pub fn warn(message: &str) {
    err(format_args!("smart5: warning: {message}\n"));
}

/// At exit: flush standard output; the failure to report, if writing it failed other than by a
/// reader that stopped early.
pub fn finish() -> Option<String> {
    if let Err(e) = std::io::stdout().lock().flush() {
        lost_stdout(e);
    }
    let e = STDOUT_ERROR.lock().ok()?.take()?;
    (e.kind() != std::io::ErrorKind::BrokenPipe)
        .then(|| format!("cannot write standard output: {e}"))
}

/// `println!` that never panics ([`out`]).
macro_rules! say {
    () => { $crate::term::out(format_args!("\n")) };
    ($($t:tt)*) => { $crate::term::out(format_args!("{}\n", format_args!($($t)*))) };
}

/// `print!` that never panics ([`out`]).
macro_rules! say_raw {
    ($($t:tt)*) => { $crate::term::out(format_args!($($t)*)) };
}

/// `eprintln!` that never panics ([`err`]).
macro_rules! note {
    ($($t:tt)*) => { $crate::term::err(format_args!("{}\n", format_args!($($t)*))) };
}

pub(crate) use {note, say, say_raw};
