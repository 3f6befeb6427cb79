//! Errors and the exit codes scripts can rely on:
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | anything else (an internal server error, a local I/O error) |
//! | 2 | bad command line (clap), bad local input, missing token |
//! | 3 | not found |
//! | 4 | unauthenticated or permission denied |
//! | 5 | the server refused the request: invalid argument, failed precondition, already exists, aborted, out of range, resource exhausted |
//! | 6 | the server is unreachable or unavailable (connection refused, UNAVAILABLE, deadline exceeded) |

use tonic::Code;

/// Why a command failed.
#[derive(Debug)]
pub enum CliError {
    /// The server answered with an error status.
    Status(tonic::Status),
    /// The gateway could not be reached.
    Connect(String),
    /// The user's input is wrong before anything is sent.
    Usage(String),
    /// A local failure (file I/O, encoding).
    Local(String),
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CliError::Status(s) => write!(f, "{}: {}", code_name(s.code()), s.message()),
            CliError::Connect(m) => write!(f, "unavailable: {m}"),
            CliError::Usage(m) => write!(f, "usage: {m}"),
            CliError::Local(m) => write!(f, "{m}"),
        }
    }
}

impl From<tonic::Status> for CliError {
    fn from(s: tonic::Status) -> Self {
        CliError::Status(s)
    }
}

impl From<std::io::Error> for CliError {
    fn from(e: std::io::Error) -> Self {
        CliError::Local(e.to_string())
    }
}

/// The gRPC code in lower case words (`not found`).
pub fn code_name(c: Code) -> String {
    format!("{c:?}").chars().fold(String::new(), |mut s, ch| {
        if ch.is_uppercase() && !s.is_empty() {
            s.push(' ');
        }
        s.push(ch.to_ascii_lowercase());
        s
    })
}

impl CliError {
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Status(s) => match s.code() {
                Code::NotFound => 3,
                Code::Unauthenticated | Code::PermissionDenied => 4,
                Code::InvalidArgument
                | Code::FailedPrecondition
                | Code::AlreadyExists
                | Code::Aborted
                | Code::OutOfRange
                | Code::ResourceExhausted => 5,
                Code::Unavailable | Code::DeadlineExceeded => 6,
                _ => 1,
            },
            CliError::Connect(_) => 6,
            CliError::Usage(_) => 2,
            CliError::Local(_) => 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_and_names() {
        assert_eq!(CliError::Status(tonic::Status::not_found("x")).exit_code(), 3);
        assert_eq!(CliError::Status(tonic::Status::permission_denied("x")).exit_code(), 4);
        assert_eq!(CliError::Status(tonic::Status::failed_precondition("x")).exit_code(), 5);
        assert_eq!(CliError::Connect("x".into()).exit_code(), 6);
        assert_eq!(code_name(Code::FailedPrecondition), "failed precondition");
    }
}
