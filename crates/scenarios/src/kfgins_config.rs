//! KF-GINS configuration
