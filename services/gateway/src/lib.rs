//! The one gRPC endpoint: auth, routing to backends, health and reflection.
