//! # scenarios
//!
//! Scenario files, data readers, outputs and evaluation for navfuse.

pub mod evaluation;
pub mod kfgins_config;
pub mod output;
pub mod readers;
