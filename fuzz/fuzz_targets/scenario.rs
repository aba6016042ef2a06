//! The scenario loader: YAML parsing, the schema, validation and the data-path expansion
//! (the whole input is the scenario file).
#![no_main]

use libfuzzer_sys::fuzz_target;
use scenarios::parse_scenario;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = parse_scenario("scenarios/fuzz/scenario.yaml".as_ref(), text);
    }
});
