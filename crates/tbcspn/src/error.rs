//! The engine's error type.

use crate::event::DropReason;
use crate::net::NetError;
use crate::time::Time;
use crate::token::TokenId;
use std::fmt;

/// What callers can branch on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The caller passed a time earlier than the engine's clock.
    Time,
    /// A token was refused; the record says why.
    Dropped,
    /// A net failed validation.
    Net,
}

#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Error {
    TimeWentBackwards { now: Time, clock: Time },
    Dropped { token: TokenId, reason: DropReason },
    Net(Vec<NetError>),
}

impl Error {
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::TimeWentBackwards { .. } => ErrorKind::Time,
            Error::Dropped { .. } => ErrorKind::Dropped,
            Error::Net(_) => ErrorKind::Net,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::TimeWentBackwards { now, clock } => {
                write!(
                    f,
                    "time went backwards: {now} is before the engine clock {clock}"
                )
            }
            Error::Dropped { token, reason } => {
                let why = serde_json::to_string(reason).unwrap_or_default();
                write!(f, "token {token} was dropped: {why}")
            }
            Error::Net(errors) => {
                for (i, e) in errors.iter().enumerate() {
                    if i > 0 {
                        writeln!(f)?;
                    }
                    write!(f, "{e}")?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for Error {}
