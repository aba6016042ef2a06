//! The root package's integration tests, one test binary (one link of the whole workspace
//! instead of one per file: most of the CI build time was linking). Each module is one
//! concern; run one with `cargo test --release --test integration <module>::`. Two stay
//! binaries of their own: `hot_path_allocations` (its counting global allocator must see no
//! other test) and `registry_unlisted_plugin` (it links a deliberately broken plug-in).

mod fault_injection;

mod adaptive_noise;
mod cli_errors;
mod cli_measurements;
mod consistency;
mod constraints;
mod divergence_exit;
mod gnss_calibration;
mod gnss_correlated_error;
mod gnss_faults;
mod icm20602_constraints;
mod import_graph;
mod imu_gaps;
mod in_motion_alignment;
mod job_array;
mod kfgins_compat;
mod kingston_parity;
mod nhc_lever_arm;
mod observer_kingston;
mod odometer_latency;
mod output_safety;
mod self_configuring_detector;
mod smoothing;
mod study_adaptive;
mod study_integrity;
mod support;
mod utf8_bom;
mod wrong_declarations;
