//! estimator-core
