//! Live collaboration session service.
