//! The KF-GINS GNSS reader (the whole input is the file).
#![no_main]

use libfuzzer_sys::fuzz_target;
use navfuse_fuzz::{gnss_kfgins_source, source, NAME};
use scenarios::readers::GnssReader;

fuzz_target!(|data: &[u8]| {
    if let Ok(mut r) = GnssReader::from_reader(&gnss_kfgins_source(), NAME.as_ref(), source(data)) {
        for fix in r.by_ref() {
            if fix.is_err() {
                break;
            }
        }
        let _ = r.warnings();
    }
});
