//! Outputs
