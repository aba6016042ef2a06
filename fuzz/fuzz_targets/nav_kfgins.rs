//! The KF-GINS `.nav` reader (reference trajectory; the whole input is the file).
#![no_main]

use libfuzzer_sys::fuzz_target;
use navfuse_fuzz::{reference_source, source, NAME};
use scenarios::readers::load_reference_from;

fuzz_target!(|data: &[u8]| {
    let _ = load_reference_from(&reference_source(0), NAME.as_ref(), source(data));
});
