//! Time-ordered data and the cursor that walks it in step with the filter.
//!
//! A [`Series`] is a cloneable handle on a time-ordered series of samples (GNSS fixes, vehicle
//! speeds, any type that is [`Timed`]). It is backed either by memory (`Vec<T>` or `Arc<[T]>`
//! converted with `.into()`, what library users and unit tests do) or by a *stream factory*
//! ([`Series::streamed`]), a function that opens a fresh reader of the series each time it is
//! called (what a file-backed runner does, so that a run holds O(1) of those data whatever its
//! duration).
//!
//! Each measurement opens its own [`SeriesCursor`] when it attaches and pulls the samples in
//! time order; the cursor holds one sample of look-ahead and nothing else. A read error of a
//! streamed series (the file changed under the run) is kept by the cursor and reported by the
//! measurement as a [`MeasurementError`](crate::MeasurementError) at its next update
//! ([`SeriesCursor::check`]), so that the run stops with an error naming the file and the line.
//!
//! ```
//! use estimator_core::{Series, SeriesCursor};
//! // Sample times (s); f64 is `Timed` by itself.
//! let data: Series<f64> = vec![1.0, 2.0, 3.0005, 5.0].into();
//! let mut cursor = SeriesCursor::open(&data);
//! // The filter is at t = 3 s: the older samples are skipped, the one within 1 ms is taken.
//! assert_eq!(cursor.take(3.0, 1e-3), Some(3.0005));
//! assert_eq!(cursor.next_time(), Some(5.0));
//! ```

use std::sync::Arc;

/// An error reading a streamed series (the message names the file and the line).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SeriesError(pub String);

impl SeriesError {
    /// An error with the message of `e`.
    pub fn from_display(e: impl std::fmt::Display) -> Self {
        Self(e.to_string())
    }
}

/// A stream of samples in time order, as opened by a [`Series`].
pub type SampleStream<T> = Box<dyn Iterator<Item = Result<T, SeriesError>> + Send>;

/// The factory of a streamed series: opens a fresh stream from the first sample.
type Opener<T> = Arc<dyn Fn() -> Result<SampleStream<T>, SeriesError> + Send + Sync>;

/// A sample with a time stamp (s).
pub trait Timed {
    /// Time of the sample (s).
    fn t_s(&self) -> f64;
}

impl Timed for f64 {
    fn t_s(&self) -> f64 {
        *self
    }
}

/// A time-ordered series of samples, in memory or streamed (see the module documentation).
/// Cloning is cheap: the samples (or the factory) are shared.
pub struct Series<T> {
    kind: Kind<T>,
}

enum Kind<T> {
    Memory(Arc<[T]>),
    Stream { len: usize, open: Opener<T> },
}

impl<T> Clone for Series<T> {
    fn clone(&self) -> Self {
        let kind = match &self.kind {
            Kind::Memory(d) => Kind::Memory(Arc::clone(d)),
            Kind::Stream { len, open } => Kind::Stream { len: *len, open: Arc::clone(open) },
        };
        Self { kind }
    }
}

impl<T> Default for Series<T> {
    fn default() -> Self {
        Self { kind: Kind::Memory(Arc::from(Vec::new())) }
    }
}

impl<T> std::fmt::Debug for Series<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.kind {
            Kind::Memory(d) => write!(f, "Series(memory, {} samples)", d.len()),
            Kind::Stream { len, .. } => write!(f, "Series(streamed, {len} samples)"),
        }
    }
}

impl<T> From<Arc<[T]>> for Series<T> {
    fn from(data: Arc<[T]>) -> Self {
        Self { kind: Kind::Memory(data) }
    }
}

impl<T> From<Vec<T>> for Series<T> {
    fn from(data: Vec<T>) -> Self {
        Self { kind: Kind::Memory(Arc::from(data)) }
    }
}

/// A stream over a series in memory.
struct MemoryStream<T> {
    data: Arc<[T]>,
    next: usize,
}

impl<T: Copy> Iterator for MemoryStream<T> {
    type Item = Result<T, SeriesError>;

    fn next(&mut self) -> Option<Self::Item> {
        let s = *self.data.get(self.next)?;
        self.next += 1;
        Some(Ok(s))
    }
}

impl<T: Copy + Send + Sync + 'static> Series<T> {
    /// A streamed series of `len` samples: `open` is called by every cursor (at `attach`) to
    /// read the series from its first sample. `len` is what [`len`](Self::len) reports (the
    /// caller counted the samples when it validated the source).
    pub fn streamed(
        len: usize,
        open: impl Fn() -> Result<SampleStream<T>, SeriesError> + Send + Sync + 'static,
    ) -> Self {
        Self { kind: Kind::Stream { len, open: Arc::new(open) } }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        match &self.kind {
            Kind::Memory(d) => d.len(),
            Kind::Stream { len, .. } => *len,
        }
    }

    /// True when the series has no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The samples, when the series is in memory.
    pub fn as_slice(&self) -> Option<&[T]> {
        match &self.kind {
            Kind::Memory(d) => Some(d),
            Kind::Stream { .. } => None,
        }
    }

    /// A fresh stream from the first sample.
    pub fn open(&self) -> Result<SampleStream<T>, SeriesError> {
        match &self.kind {
            Kind::Memory(d) => Ok(Box::new(MemoryStream { data: Arc::clone(d), next: 0 })),
            Kind::Stream { open, .. } => open(),
        }
    }
}

fn keep_all<T>(_: &T) -> bool {
    true
}

/// Walks a [`Series`] in step with the filter: drops samples older than the filter time and
/// finds the one within the time tolerance of the current epoch. It holds its own stream and
/// one sample of look-ahead; samples for which `keep` is false are skipped as they are read.
///
/// A clone opens a fresh stream over the same series, from its first sample (the samples
/// older than the next epoch are then skipped by [`take`](Self::take) as usual).
pub struct SeriesCursor<T> {
    series: Series<T>,
    keep: fn(&T) -> bool,
    stream: Option<SampleStream<T>>,
    head: Option<T>,
    error: Option<SeriesError>,
}

impl<T: Copy + Timed + Send + Sync + 'static> SeriesCursor<T> {
    /// A cursor at the first sample of `series`.
    pub fn open(series: &Series<T>) -> Self {
        Self::open_where(series, keep_all)
    }

    /// A cursor at the first sample of `series` for which `keep` is true (the others are
    /// skipped). An error opening or reading the series is kept: see [`error`](Self::error).
    pub fn open_where(series: &Series<T>, keep: fn(&T) -> bool) -> Self {
        let mut c = Self { series: series.clone(), keep, stream: None, head: None, error: None };
        match series.open() {
            Ok(s) => {
                c.stream = Some(s);
                c.pull();
            }
            Err(e) => c.error = Some(e),
        }
        c
    }

    /// Reads the next kept sample into the look-ahead (none at the end or after an error).
    fn pull(&mut self) {
        self.head = None;
        let Some(stream) = self.stream.as_mut() else {
            return;
        };
        for item in stream.by_ref() {
            match item {
                Ok(s) if (self.keep)(&s) => {
                    self.head = Some(s);
                    return;
                }
                Ok(_) => {}
                Err(e) => {
                    self.error = Some(e);
                    break;
                }
            }
        }
        self.stream = None;
    }

    /// The error that ended the stream, if any (the samples before it were delivered).
    pub fn error(&self) -> Option<&SeriesError> {
        self.error.as_ref()
    }

    /// `Err` with the error that ended the stream, as a plug-in reports it (a data error).
    pub fn check(&self) -> Result<(), crate::MeasurementError> {
        match &self.error {
            Some(e) => Err(crate::MeasurementError::Data(e.to_string())),
            None => Ok(()),
        }
    }

    /// The next unused sample.
    pub fn peek(&self) -> Option<&T> {
        self.head.as_ref()
    }

    /// Time of the next unused sample.
    pub fn next_time(&self) -> Option<f64> {
        self.head.as_ref().map(Timed::t_s)
    }

    /// The next unused sample, consuming it.
    pub fn pop(&mut self) -> Option<T> {
        let s = self.head.take()?;
        self.pull();
        Some(s)
    }

    /// The sample within `tol_s` of `t_s`, if any, consuming it; samples older than
    /// `t_s − tol_s` are skipped.
    pub fn take(&mut self, t_s: f64, tol_s: f64) -> Option<T> {
        while self.head.as_ref().is_some_and(|s| s.t_s() < t_s - tol_s) {
            self.pull();
        }
        match self.head {
            Some(s) if (s.t_s() - t_s).abs() <= tol_s => {
                self.pull();
                Some(s)
            }
            _ => None,
        }
    }
}

impl<T> Default for SeriesCursor<T> {
    fn default() -> Self {
        Self { series: Series::default(), keep: keep_all, stream: None, head: None, error: None }
    }
}

impl<T: Copy + Timed + Send + Sync + 'static> Clone for SeriesCursor<T> {
    fn clone(&self) -> Self {
        Self::open_where(&self.series, self.keep)
    }
}

impl<T> std::fmt::Debug for SeriesCursor<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SeriesCursor")
            .field("series", &self.series)
            .field("has_next", &self.head.is_some())
            .field("error", &self.error)
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursor_skips_old_and_takes_current() {
        let d: Series<f64> = vec![1.0, 2.0, 3.0005, 5.0].into();
        let mut c = SeriesCursor::open(&d);
        assert_eq!(c.take(0.5, 1e-3), None);
        assert_eq!(c.next_time(), Some(1.0));
        assert_eq!(c.take(3.0, 1e-3), Some(3.0005));
        assert_eq!(c.take(3.0, 1e-3), None);
        assert_eq!(c.next_time(), Some(5.0));
        assert_eq!(c.pop(), Some(5.0));
        assert_eq!((c.next_time(), c.error()), (None, None));
    }

    #[test]
    fn streamed_series_gives_the_memory_samples_and_keeps_a_read_error() {
        let v = vec![1.0, 2.0, 3.0, 4.0];
        let mem: Series<f64> = v.clone().into();
        let streamed = Series::streamed(v.len(), move || {
            let items: Vec<Result<f64, SeriesError>> = v.iter().copied().map(Ok).collect();
            Ok(Box::new(items.into_iter()) as SampleStream<f64>)
        });
        assert_eq!(streamed.len(), 4);
        let drain = |s: &Series<f64>| {
            let mut c = SeriesCursor::open_where(s, |x| *x != 3.0);
            std::iter::from_fn(move || c.pop()).collect::<Vec<_>>()
        };
        assert_eq!(drain(&streamed), vec![1.0, 2.0, 4.0]);
        assert_eq!(drain(&streamed), drain(&mem));

        let failing = Series::streamed(3, || {
            let items = vec![Ok(1.0), Err(SeriesError("f.txt:2: bad".into())), Ok(3.0)];
            Ok(Box::new(items.into_iter()) as SampleStream<f64>)
        });
        let mut c = SeriesCursor::open(&failing);
        assert_eq!(c.take(1.0, 1e-3), Some(1.0));
        assert_eq!(c.next_time(), None);
        assert_eq!(c.error().map(|e| e.0.as_str()), Some("f.txt:2: bad"));
        let c2 = c.clone();
        assert_eq!(c2.next_time(), Some(1.0), "a clone starts again from the first sample");
    }
}
