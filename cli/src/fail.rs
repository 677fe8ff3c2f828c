//! How `smart5` fails: an error message and the exit code that says what kind of failure it was.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | the system failed: a file could not be written, an interface could not be opened, a bus error |
//! | 2 | usage: an option or argument that cannot work (clap's own parse errors use 2 as well) |
//! | 3 | bad input: a file or setting that is unreadable or out of range; nothing was written |
//! | 4 | the run ended in a fault or a stop: the drive faulted or the controller stopped for any reason other than finishing, or its path left the model's (outputs are written: they are the evidence) |
//! | 5 | `trace diff`: the traces differ |

use std::fmt;
use std::process::ExitCode;

/// The exit codes, for `--help`.
pub const EXIT_CODES: &str = "Exit codes: 0 success; 1 system failure (I/O, interface); 2 usage error; \
3 bad input (file or setting unreadable or out of range; nothing written); 4 the run ended in a \
fault or a stop (outputs written); 5 trace diff: the traces differ.";

/// What kind of failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// I/O, the interface, the bus.
    System,
    /// An option that cannot work.
    Usage,
    /// An input file or setting that is unreadable or out of range.
    Input,
    /// The run ended in a drive fault or a controller stop.
    Run,
    /// Two traces compared differ.
    Differ,
}

/// A failure of a subcommand.
#[derive(Debug)]
pub struct Fail {
    /// What kind.
    pub kind: Kind,
    /// What went wrong, where.
    pub message: String,
}

impl Fail {
    /// A failure of the system: a file that could not be written, an interface, the bus.
    pub fn system(message: impl fmt::Display) -> Self {
        Self {
            kind: Kind::System,
            message: message.to_string(),
        }
    }
    /// A usage error.
    pub fn usage(message: impl Into<String>) -> Self {
        Self {
            kind: Kind::Usage,
            message: message.into(),
        }
    }
    /// A bad input.
    pub fn input(message: impl fmt::Display) -> Self {
        Self {
            kind: Kind::Input,
            message: message.to_string(),
        }
    }
    /// A run that ended in a fault or a stop.
    pub fn run(message: impl Into<String>) -> Self {
        Self {
            kind: Kind::Run,
            message: message.into(),
        }
    }
    /// Two traces differ (`trace diff`).
    pub fn differ(message: impl Into<String>) -> Self {
        Self {
            kind: Kind::Differ,
            message: message.into(),
        }
    }
    /// The process's exit code.
    pub fn exit_code(&self) -> ExitCode {
        ExitCode::from(match self.kind {
            Kind::System => 1,
            Kind::Usage => 2,
            Kind::Input => 3,
            Kind::Run => 4,
            Kind::Differ => 5,
        })
    }
}

/// A failure of a run on a bus: the interface, the socket, the trace are the system's (exit 1); a
/// run put together with two periods is a bad setting (exit 3).
impl From<host_sim::RunError> for Fail {
    fn from(e: host_sim::RunError) -> Self {
        match e {
            host_sim::RunError::PeriodMismatch { .. } => Self::input(e),
            _ => Self::system(e),
        }
    }
}

/// An experiment that could not run: demonstrations it cannot learn from are bad input (exit 3),
/// a failed run or a world that cannot be built is the system's (exit 1).
impl From<smart5_experiments::ExperimentError> for Fail {
    fn from(e: smart5_experiments::ExperimentError) -> Self {
        use smart5_experiments::ExperimentError as E;
        match e {
            E::Run(r) => r.into(),
            E::World(_) => Self::system(e),
            E::Train(_) | E::Export(_) | E::Controller(_) | E::NoDemonstrations => Self::input(e),
        }
    }
}

impl fmt::Display for Fail {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

/// A subcommand's result.
pub type Result<T = ()> = std::result::Result<T, Fail>;
