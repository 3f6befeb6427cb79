//! The localization service's errors and their one mapping to gRPC status.

use sim_kit::service_error::InvalidRequest;
use tonic::Status;

/// Everything that can go wrong in a localization call.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    #[error("{0} is not implemented yet")]
    Unimplemented(&'static str),
}

impl From<sim_kit::names::NameError> for Error {
    fn from(e: sim_kit::names::NameError) -> Self {
        Error::Invalid(e.into())
    }
}

impl From<sim_kit::convert::ConvertError> for Error {
    fn from(e: sim_kit::convert::ConvertError) -> Self {
        Error::Invalid(e.into())
    }
}

impl From<Error> for Status {
    fn from(e: Error) -> Status {
        match e {
            Error::Invalid(e) => e.into(),
            Error::Unimplemented(what) => Status::unimplemented(format!("localization: {what} is not implemented yet")),
        }
    }
}
