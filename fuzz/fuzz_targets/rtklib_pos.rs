//! The RTKLIB `.pos` reader: as GNSS (first byte even) or as a reference (odd); the rest is
//! the file.
#![no_main]

use libfuzzer_sys::fuzz_target;
use navfuse_fuzz::{gnss_rtklib_source, reference_source, source, split, NAME};
use scenarios::readers::{load_reference_from, GnssReader};

fuzz_target!(|data: &[u8]| {
    let (k, bytes) = split(data);
    if k % 2 == 0 {
        if let Ok(mut r) = GnssReader::from_reader(&gnss_rtklib_source(), NAME.as_ref(), source(bytes)) {
            for fix in r.by_ref() {
                if fix.is_err() {
                    break;
                }
            }
            let _ = r.warnings();
        }
    } else {
        let _ = load_reference_from(&reference_source(1), NAME.as_ref(), source(bytes));
    }
});
