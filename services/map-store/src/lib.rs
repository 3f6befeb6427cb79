//! Map store gRPC service.
