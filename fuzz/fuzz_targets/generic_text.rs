//! The generic column reader: GNSS (first byte 0, 1 mod 4: the Kingston and rtklib-drive
//! descriptions), reference (2) and vehicle speed (3); the rest is the file.
#![no_main]

use libfuzzer_sys::fuzz_target;
use navfuse_fuzz::{gnss_text_source, reference_source, source, speed_source, split, NAME};
use scenarios::readers::{load_reference_from, GnssReader, SpeedReader};

fuzz_target!(|data: &[u8]| {
    let (k, bytes) = split(data);
    match k % 4 {
        0 | 1 => {
            if let Ok(mut r) = GnssReader::from_reader(&gnss_text_source(k % 4), NAME.as_ref(), source(bytes))
            {
                for fix in r.by_ref() {
                    if fix.is_err() {
                        break;
                    }
                }
                let _ = r.warnings();
            }
        }
        2 => {
            let _ = load_reference_from(&reference_source(2), NAME.as_ref(), source(bytes));
        }
        _ => {
            if let Ok(r) = SpeedReader::from_reader(&speed_source(), NAME.as_ref(), source(bytes)) {
                for s in r {
                    if s.is_err() {
                        break;
                    }
                }
            }
        }
    }
});
