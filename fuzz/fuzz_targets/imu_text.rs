//! The IMU text reader (KF-GINS increments and generic columns): first byte picks the
//! description ([`navfuse_fuzz::imu_source`]), the rest is the file.
#![no_main]

use libfuzzer_sys::fuzz_target;
use navfuse_fuzz::{imu_source, source, split, NAME};
use scenarios::readers::ImuReader;

fuzz_target!(|data: &[u8]| {
    let (k, bytes) = split(data);
    if let Ok(mut r) = ImuReader::from_reader(&imu_source(k), NAME.as_ref(), source(bytes)) {
        for inc in r.by_ref() {
            if inc.is_err() {
                break;
            }
        }
        let _ = (r.warnings().len(), ImuReader::count(&r), r.nominal_dt_s());
    }
});
