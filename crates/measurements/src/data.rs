//! Sensor data shared by the measurement plug-ins, and the cursor that walks a time series in
//! step with the filter.

use ins_models::{GnssFix, SpeedSample};
use std::sync::Arc;

/// The data of a scenario that measurements attach to.
#[derive(Debug, Clone, Default)]
pub struct SensorData {
    /// GNSS fixes in time order (outages already removed).
    pub gnss: Arc<[GnssFix]>,
    /// Vehicle speeds in time order.
    pub speed: Arc<[SpeedSample]>,
}

/// Walks a time-ordered series: drops samples older than the filter time and finds the one
/// within the time tolerance of the current epoch.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DataCursor {
    next: usize,
}

impl DataCursor {
    /// Time of the next unused sample.
    pub fn next_time<T>(&self, data: &[T], time: impl Fn(&T) -> f64) -> Option<f64> {
        data.get(self.next).map(time)
    }

    /// The index of the sample within `tol_s` of `t_s`, if any, consuming it; samples older
    /// than `t_s − tol_s` are skipped.
    pub fn take<T>(&mut self, data: &[T], t_s: f64, tol_s: f64, time: impl Fn(&T) -> f64) -> Option<usize> {
        while self.next < data.len() && time(&data[self.next]) < t_s - tol_s {
            self.next += 1;
        }
        match data.get(self.next) {
            Some(d) if (time(d) - t_s).abs() <= tol_s => {
                self.next += 1;
                Some(self.next - 1)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursor_skips_old_and_takes_current() {
        let d = [1.0, 2.0, 3.0005, 5.0];
        let mut c = DataCursor::default();
        assert_eq!(c.take(&d, 0.5, 1e-3, |x| *x), None);
        assert_eq!(c.next_time(&d, |x| *x), Some(1.0));
        assert_eq!(c.take(&d, 3.0, 1e-3, |x| *x), Some(2));
        assert_eq!(c.take(&d, 3.0, 1e-3, |x| *x), None);
        assert_eq!(c.next_time(&d, |x| *x), Some(5.0));
    }
}
