//! Errors as values: every failure a user can cause carries a message that says what to fix.

use std::fmt;
use std::path::{Path, PathBuf};

/// Everything that can stop a `collide` command.
#[derive(Debug)]
pub enum Error {
    /// A file could not be read or written.
    Io {
        /// The file involved.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A malformed input or trace file: which file, which line (1-based, 0 for "whole file").
    Parse {
        /// The file that was read.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was wrong there.
        msg: String,
    },
    /// The resolve loop did not finish a step.
    NonConvergence(NonConvergence),
    /// A step had more overlapping pairs than the budget allows.
    TooDense(String),
    /// The validator found violations (with `--check` or `collide check`).
    Invalid(String),
    /// A bad combination of options or settings.
    Usage(String),
    /// An output path that cannot be written, found before any work
    /// (`format::destination`): an I/O error, named by its option.
    Unwritable(String),
    /// The run was interrupted (SIGINT, SIGTERM); the message says what was saved.
    Interrupted(String),
    /// The error another MPI rank stopped with (every rank ends with the same message and
    /// exit code).
    Rank {
        /// Exit code of the rank that failed.
        code: i32,
        /// Its message.
        msg: String,
    },
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A parse error at `line` of `path`.
    pub fn parse(path: &Path, line: usize, msg: impl Into<String>) -> Self {
        Error::Parse {
            path: path.to_path_buf(),
            line,
            msg: msg.into(),
        }
    }

    /// The process exit code for this error: 2 for bad input or usage, 3 for a run that did not
    /// converge (or was too dense to hold), 4 for a failed validation, 130 for an interrupt,
    /// 1 for I/O.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Io { .. } | Error::Unwritable(_) => 1,
            Error::Parse { .. } | Error::Usage(_) => 2,
            Error::NonConvergence(_) | Error::TooDense(_) => 3,
            Error::Invalid(_) => 4,
            Error::Rank { code, .. } => *code,
            Error::Interrupted(_) => 130,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Io { path, source } => write!(f, "{}: {}", path.display(), io_text(source)),
            // Line 0 is the whole file (a binary file has no lines).
            Error::Parse { path, line: 0, msg } => write!(f, "{}: {}", path.display(), msg),
            Error::Parse { path, line, msg } => write!(f, "{}:{}: {}", path.display(), line, msg),
            Error::NonConvergence(nc) => write!(f, "{nc}"),
            Error::TooDense(msg) => write!(f, "{msg}"),
            Error::Invalid(msg) => write!(f, "validation failed: {msg}"),
            Error::Usage(msg) | Error::Unwritable(msg) => write!(f, "{msg}"),
            Error::Rank { msg, .. } => write!(f, "{msg}"),
            Error::Interrupted(msg) => write!(f, "interrupted: {msg}"),
        }
    }
}

/// What an I/O error means to a user, without the operating system's error number.
fn io_text(e: &std::io::Error) -> String {
    use std::io::ErrorKind as K;
    match e.kind() {
        K::NotFound => "no such file or folder".into(),
        K::PermissionDenied => "permission denied".into(),
        K::IsADirectory => "is a folder, not a file".into(),
        K::NotADirectory => "a part of the path is a file, not a folder".into(),
        K::StorageFull => "no space left on the device".into(),
        _ => {
            let s = e.to_string();
            match s.find(" (os error") {
                Some(i) => s[..i].to_string(),
                None => s,
            }
        }
    }
}

impl std::error::Error for Error {}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Why a step's resolution did not finish.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// Reached `max_passes`.
    Cap,
    /// No progress in `stall_window` passes after `stall_factor` collisions per candidate.
    Stall,
}

/// A step whose resolve loop did not end with nothing colliding.
#[derive(Clone, Debug, PartialEq)]
pub struct NonConvergence {
    /// The step (1-based).
    pub step: u64,
    /// Passes run in that step.
    pub passes: u64,
    /// Discs still in a collision (with a wall or in a colliding pair).
    pub colliding_discs: usize,
    /// Cap or stall.
    pub reason: StopReason,
    /// The settings that ended it.
    pub max_passes: u64,
    /// See `max_passes`.
    pub stall_factor: u64,
    /// See `max_passes`.
    pub stall_window: u64,
}

impl fmt::Display for NonConvergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let why = match self.reason {
            StopReason::Cap => format!(
                "reached the cap of {} passes (--max-passes)",
                self.max_passes
            ),
            StopReason::Stall => format!(
                "the scene looks jammed: more than {} collisions per overlapping pair or wall disc, \
                 and no pass in the last {} resolved fewer than the fewest before \
                 (--stall-factor, --stall-window)",
                self.stall_factor, self.stall_window
            ),
        };
        write!(
            f,
            "step {}: collision resolution did not converge: {} after {} passes; {} discs still collide. \
             Use --on-cap continue to go on with collisions left.",
            self.step, why, self.passes, self.colliding_discs
        )
    }
}
