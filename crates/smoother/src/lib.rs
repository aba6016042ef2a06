//! # smoother
//!
//! Fixed-interval Rauch–Tung–Striebel smoothing of an [`estimator_core::Filter`] over any
//! nominal state `S` ([`ErrorState`] + `Clone`), built on the core's observer seam
//! ([`estimator_core::observer`]): the filter is not edited and does no extra work without the
//! smoother.
//!
//! - [`RtsRecorder`]: a [`FilterObserver`](estimator_core::FilterObserver) that stores, at the
//!   filter's update epochs only, what the backward pass needs (x⁻, x⁺, P⁻, P⁺ packed, the
//!   product of the Φ of the intervals between two epochs) and, optionally, the forward
//!   full-rate solution, in [`store::RecordStore`]s that spill to a temporary file;
//! - [`rts`]: the backward pass (the derivation is in its documentation) and the full-rate
//!   smoothed outputs by interpolating the smoothed correction onto the forward solution;
//! - [`two_filter`]: the forward/backward combination (`method: two_filter`): a
//!   [`BackwardRecorder`] on a second filter run in reverse time, combined with the forward
//!   recording by the covariances of the two, into the same full-rate outputs.
//!
//! ```ignore
//! let mut filter = Filter::new(layout.clone(), x0.clone(), process, p0.clone(), t0, opts)?;
//! filter.add_observer(Box::new(RtsRecorder::new(&layout, &x0, &p0, t0, SmootherOptions::default())));
//! /* … filter.step(…) … */
//! let rec = smoother::take_recorder::<S>(filter.take_observers()).0.unwrap();
//! let mut smoothed = rec.smooth(|epoch| { /* x_s, P_s at each update epoch, backward */ })?;
//! smoothed.for_each_output(|s| { /* full-rate smoothed state and σ, forward */ Ok(()) })?;
//! ```

#![allow(clippy::needless_range_loop)]

pub mod recorder;
pub mod rts;
pub mod store;
pub mod two_filter;

pub use recorder::{take_recorder, RtsRecorder, SmootherOptions};
pub use rts::{OutputSample, SmoothedEpoch, SmoothedRun, SmootherReport};
pub use two_filter::{backward_prior, combine, take_backward, BackwardRecorder};

/// Errors of the smoother.
#[derive(Debug, thiserror::Error)]
pub enum SmootherError {
    /// The temporary spill file could not be written or read.
    #[error("smoother spill file: {0}")]
    Spill(String),
    /// The recording is unusable (e.g. no update epoch).
    #[error("smoother: {0}")]
    Recording(String),
    /// An error of the caller's output callback.
    #[error("{0}")]
    Output(String),
}

/// Upper-triangle (row-major, i ≤ j) length of an n × n symmetric matrix.
pub(crate) fn packed_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Packs the upper triangle of the symmetric `p` into `out` (length `packed_len(n)`).
pub(crate) fn pack(p: &nalgebra::DMatrix<f64>, out: &mut [f64]) {
    let n = p.nrows();
    let mut k = 0;
    for i in 0..n {
        for j in i..n {
            out[k] = p[(i, j)];
            k += 1;
        }
    }
}

/// `dst` ← `src` (equal shapes) as one contiguous copy of the column-major storage: the
/// recorders copy the filter's n × n covariance at every IMU interval, and nalgebra's
/// `copy_from` goes element by element.
///
/// # Panics
/// When the shapes differ, as `copy_from` does.
pub(crate) fn copy_matrix(dst: &mut nalgebra::DMatrix<f64>, src: &nalgebra::DMatrix<f64>) {
    assert_eq!(dst.shape(), src.shape(), "covariance shapes differ");
    dst.as_mut_slice().copy_from_slice(src.as_slice());
}

/// Unpacks [`pack`]'s layout into the symmetric `p`.
pub(crate) fn unpack(packed: &[f64], p: &mut nalgebra::DMatrix<f64>) {
    let n = p.nrows();
    let mut k = 0;
    for i in 0..n {
        for j in i..n {
            p[(i, j)] = packed[k];
            p[(j, i)] = packed[k];
            k += 1;
        }
    }
}

use estimator_core::ErrorState;
