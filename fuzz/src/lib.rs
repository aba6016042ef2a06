//! Shared pieces of the navfuse fuzz targets: the source descriptions the readers are fuzzed
//! with (taken from the scenario files in `scenarios/`), and the split of a fuzz input into
//! the choice of description (its first byte) and the file's bytes (the rest).

use std::io::{BufRead, Cursor};
use std::path::Path;
use std::sync::OnceLock;

use scenarios::readers::{GnssSource, ImuSource, ReferenceSource, SpeedSource};

/// The name the fuzzed bytes go by in messages.
pub const NAME: &str = "fuzz-input.txt";

/// The first byte of `data` (which description to use; 0 when empty) and the rest.
pub fn split(data: &[u8]) -> (u8, &[u8]) {
    match data.split_first() {
        Some((k, rest)) => (*k, rest),
        None => (0, data),
    }
}

/// `bytes` as the buffered source the readers take.
pub fn source(bytes: &[u8]) -> Box<dyn BufRead + Send> {
    Box::new(Cursor::new(bytes.to_vec()))
}

/// The descriptions `yamls`, parsed as `T` once (`cache`), and description `k` (modulo their
/// count) of them.
fn pick<T: serde::de::DeserializeOwned + Clone>(
    cache: &'static OnceLock<Vec<T>>,
    yamls: &[&str],
    k: u8,
) -> T {
    let all = cache.get_or_init(|| {
        yamls
            .iter()
            .map(|text| match scenarios::load::from_yaml_str(Path::new("fuzz-source.yaml"), text) {
                Ok(s) => s,
                Err(e) => panic!("fuzz source description does not parse: {e}"),
            })
            .collect()
    });
    all[usize::from(k) % all.len()].clone()
}

/// IMU descriptions: Kingston (text, RFU axes), rtklib drive (accel first, a rotation),
/// KF-GINS increments, comma-separated with a header line and increments.
pub fn imu_source(k: u8) -> ImuSource {
    pick(
        {
            static C: OnceLock<Vec<ImuSource>> = OnceLock::new();
            &C
        },
        &[
            "{format: text, path: x, rate_hz: 10, time_column: 0, gyro_columns: [1, 2, 3], \
              accel_columns: [4, 5, 6], gyro_unit: rad_per_s, accel_unit: m_per_s2, axes: rfu}",
            "{format: text, path: x, rate_hz: 100, time_offset_s: -0.075, time_column: 0, \
              accel_columns: [1, 2, 3], gyro_columns: [4, 5, 6], accel_unit: m_per_s2, \
              gyro_unit: rad_per_s, sensor_to_body: [[-0.98866, -0.09259, 0.11823], \
              [-0.09324, 0.99564, 0.0], [-0.11772, -0.01102, -0.99299]]}",
            "{format: kfgins, path: x, rate_hz: 200}",
            "{format: text, path: x, delimiter: comma, header_lines: 1, gyro_unit: rad, \
              accel_unit: m_per_s}",
        ],
        k,
    )
}

/// KF-GINS GNSS description.
pub fn gnss_kfgins_source() -> GnssSource {
    pick(
        {
            static C: OnceLock<Vec<GnssSource>> = OnceLock::new();
            &C
        },
        &["{format: kfgins, path: x}"],
        0,
    )
}

/// RTKLIB `.pos` GNSS description.
pub fn gnss_rtklib_source() -> GnssSource {
    pick(
        {
            static C: OnceLock<Vec<GnssSource>> = OnceLock::new();
            &C
        },
        &["{format: rtklib_pos, path: x, max_quality: 2}"],
        0,
    )
}

/// Generic text GNSS descriptions: Kingston (MSL heights, ENU velocity) and the rtklib drive
/// (week column, quality, velocity std).
pub fn gnss_text_source(k: u8) -> GnssSource {
    pick(
        {
            static C: OnceLock<Vec<GnssSource>> = OnceLock::new();
            &C
        },
        &[
            "{format: text, path: x, time_column: 0, lat_column: 1, lon_column: 2, \
              height_column: 3, height: msl, undulation_m: -34.10, pos_std_columns: [4, 5, 6], \
              vel_columns: [7, 8, 9], vel_frame: enu}",
            "{format: text, path: x, week_column: 0, time_column: 1, lat_column: 2, \
              lon_column: 3, height_column: 4, quality_column: 5, max_quality: 2, \
              pos_std_columns: [7, 8, 9], vel_columns: [10, 11, 12], vel_frame: enu, \
              vel_std_columns: [13, 14, 15]}",
        ],
        k,
    )
}

/// Reference descriptions: KF-GINS `.nav`, RTKLIB `.pos`, Kingston text (azimuth yaw).
pub fn reference_source(k: u8) -> ReferenceSource {
    pick(
        {
            static C: OnceLock<Vec<ReferenceSource>> = OnceLock::new();
            &C
        },
        &[
            "{format: kfgins_nav, path: x}",
            "{format: rtklib_pos, path: x}",
            "{format: text, path: x, time_column: 0, lat_column: 1, lon_column: 2, \
              height_column: 3, vel_columns: [4, 5, 6], vel_frame: enu, rpy_columns: [7, 8, 9], \
              yaw_convention: azimuth_0_360}",
        ],
        k,
    )
}

/// Vehicle-speed description (Kingston OBD-II).
pub fn speed_source() -> SpeedSource {
    pick(
        {
            static C: OnceLock<Vec<SpeedSource>> = OnceLock::new();
            &C
        },
        &["{format: text, path: x, time_column: 0, speed_column: 1}"],
        0,
    )
}
