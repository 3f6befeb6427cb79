//! Segmentation and measurement service.
