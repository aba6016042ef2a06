//! The KF-GINS configuration importer: detection, parsing, validation and the conversion to
//! a scenario (the whole input is the configuration file).
#![no_main]

use libfuzzer_sys::fuzz_target;
use scenarios::import::parse_kfgins;
use scenarios::kfgins_config::is_kfgins_config;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = is_kfgins_config(text);
        let _ = parse_kfgins("project/kf-gins.yaml".as_ref(), text.to_string());
    }
});
