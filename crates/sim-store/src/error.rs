//! Typed store errors.

/// Result of a store operation.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Why a store operation failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The resource (or a resource it refers to) does not exist.
    #[error("{kind} {name:?} not found")]
    NotFound { kind: &'static str, name: String },
    /// A resource with that name already exists.
    #[error("{kind} {name:?} already exists")]
    AlreadyExists { kind: &'static str, name: String },
    /// The caller's expected version differs from the stored one.
    #[error("version conflict: current version {current_version}")]
    Conflict { current_version: i64 },
    /// The input is malformed (bad page token, bad geometry, ...).
    #[error("{0}")]
    InvalidArgument(String),
    /// The database failed.
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    /// Migrations failed.
    #[error("migration error: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// The object store failed.
    #[error("object store error: {0}")]
    Object(String),
    /// Stored data could not be decoded (a bug or a corrupted row).
    #[error("corrupt stored data: {0}")]
    Corrupt(String),
}

impl Error {
    /// Shorthand for [`Error::NotFound`].
    pub(crate) fn not_found(kind: &'static str, name: impl std::fmt::Display) -> Error {
        Error::NotFound { kind, name: name.to_string() }
    }

    /// Shorthand for [`Error::InvalidArgument`].
    pub(crate) fn invalid(msg: impl Into<String>) -> Error {
        Error::InvalidArgument(msg.into())
    }

    /// Whether the failure is transient (pool exhausted, connection lost).
    pub fn is_unavailable(&self) -> bool {
        matches!(self, Error::Database(sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed | sqlx::Error::Io(_)))
    }
}

/// A stored id that is not a valid resource id: the row was not written by
/// this store.
impl From<sim_kit::names::NameError> for Error {
    fn from(e: sim_kit::names::NameError) -> Self {
        Error::Corrupt(format!("stored name: {e}"))
    }
}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::Object(e.to_string())
    }
}

/// NotFound if the row is absent, otherwise Conflict with its version: what a
/// conditional UPDATE/DELETE that touched no row means.
pub(crate) fn missing_or_conflict(current: Option<i64>, kind: &'static str, name: impl std::fmt::Display) -> Error {
    match current {
        Some(current_version) => Error::Conflict { current_version },
        None => Error::not_found(kind, name),
    }
}

/// Maps an INSERT failure: unique violations become AlreadyExists, foreign-key
/// violations go through `fk` (given the constraint name), the rest stay Database.
pub(crate) fn insert_error(
    e: sqlx::Error,
    kind: &'static str,
    name: impl std::fmt::Display,
    fk: impl Fn(&str) -> Error,
) -> Error {
    if let sqlx::Error::Database(db) = &e {
        match db.code().as_deref() {
            Some("23505") => return Error::AlreadyExists { kind, name: name.to_string() },
            Some("23503") => return fk(db.constraint().unwrap_or("")),
            Some("23514") => {
                return Error::invalid(format!("{kind}: value violates {}", db.constraint().unwrap_or("a check")));
            }
            _ => {}
        }
    }
    Error::Database(e)
}
