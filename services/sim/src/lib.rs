//! All five SIM services in one process.
