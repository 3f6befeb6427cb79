//! Localization service: spatial anchors, SSL, MSL, panoramas.
