//! End-to-end tests of the whole SIM stack.
