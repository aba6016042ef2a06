//! The IMU samples of the forward span in reverse time, for the two-filter smoother's backward
//! filter ([`super::backward`]), in bounded memory.
//!
//! The forward samples are kept once, in time order, into a [`smoother::store::RecordStore`]
//! (the smoother's one spill store: the first `memory_bytes` in memory, the rest in an
//! anonymous temporary file that the operating system deletes when the store is dropped, on
//! every path, an error or a panic included) and read back from the last, a block at a time.
//! Peak memory is the store's budget plus its two 256 KiB buffers whatever the drive's length
//! (the samples held in a `Vec` took 64 B each: 46 MB on a 1 h drive at 200 Hz).
//!
//! A run keeps them as its forward pass processes them ([`ForwardImu`], fed by
//! [`super::forward`]: the IMU file is not read and parsed a second time); [`ReversedImu::load`]
//! takes them from any time-ordered series.
//!
//! With forward samples t_0 < … < t_{N−1} (increment i covers (t_{i−1}, t_i]) and
//! τ = S − t, reversed increment j = 0 … N−2 is built from forward samples i = N−2−j and
//! i + 1:
//!
//! > τ_j = S − t_i,  dt_j = t_{i+1} − t_i,  Δθ_j = −Δθ_{i+1},  Δv_j = Δv_{i+1}
//!
//! (the increment of (t_i, t_{i+1}] run backwards ends at τ = S − t_i; the derivation of the
//! signs is in [`super::backward`]).

use super::backward::mirror;
use crate::error::ScenarioError;
use ins_models::ImuIncrement;
use nalgebra::Vector3;
use smoother::store::RecordStore;
use std::collections::VecDeque;

/// Values of one stored sample: t, dt, Δθ (3), Δv (3).
const RECORD_LEN: usize = 8;

/// Intervals (the last ones of the forward span) whose median is the nominal sample interval.
const NOMINAL_DT_SAMPLES: usize = 1000;

/// The forward span's IMU samples, stored for reading in reverse ([module docs](self)).
pub struct ReversedImu {
    store: RecordStore,
    mirror_s: f64,
    nominal_dt_s: f64,
    /// Reversed increments not yet read.
    left: usize,
    /// The forward sample read last (the later one of the next pair).
    later: Option<[f64; RECORD_LEN]>,
}

fn spill(e: smoother::SmootherError) -> ScenarioError {
    ScenarioError::Other(format!("backward filter (two_filter): IMU samples: {e}"))
}

fn encode(s: &ImuIncrement) -> [f64; RECORD_LEN] {
    let (a, b) = (s.dtheta_rad, s.dvel_mps);
    [s.t_s, s.dt_s, a.x, a.y, a.z, b.x, b.y, b.z]
}

fn decode(r: &[f64; RECORD_LEN]) -> ImuIncrement {
    ImuIncrement {
        t_s: r[0],
        dt_s: r[1],
        dtheta_rad: Vector3::new(r[2], r[3], r[4]),
        dvel_mps: Vector3::new(r[5], r[6], r[7]),
    }
}

/// The forward span's IMU samples kept in time order as they come (the forward pass pushes
/// every sample it processes, the first included), for [`ForwardImu::reversed`].
pub struct ForwardImu {
    store: RecordStore,
    last_dts: VecDeque<f64>,
    prev_t_s: Option<f64>,
    t_first_s: f64,
    tol_s: f64,
}

impl ForwardImu {
    /// An empty store for the span starting at `t_first_s` (samples before `t_first_s` −
    /// `tol_s` are skipped), keeping at most `memory_bytes` in memory.
    pub fn new(t_first_s: f64, tol_s: f64, memory_bytes: usize) -> Self {
        Self {
            store: RecordStore::new(RECORD_LEN, memory_bytes),
            last_dts: VecDeque::with_capacity(NOMINAL_DT_SAMPLES),
            prev_t_s: None,
            t_first_s,
            tol_s,
        }
    }

    /// Keeps `sample` (the next one in time order). Fails on a spill error.
    pub fn push(&mut self, sample: &ImuIncrement) -> Result<(), ScenarioError> {
        if sample.t_s < self.t_first_s - self.tol_s {
            return Ok(());
        }
        if let Some(p) = self.prev_t_s {
            if self.last_dts.len() == NOMINAL_DT_SAMPLES {
                self.last_dts.pop_front();
            }
            self.last_dts.push_back(sample.t_s - p);
        }
        self.prev_t_s = Some(sample.t_s);
        self.store.push(&encode(sample)).map_err(spill)
    }

    /// The samples kept, to be read in reverse time τ = `mirror_s` − t. Fails on a spill
    /// error or fewer than two samples.
    pub fn reversed(self, mirror_s: f64) -> Result<ReversedImu, ScenarioError> {
        let Self { mut store, last_dts, .. } = self;
        store.flush().map_err(spill)?;
        if store.len() < 2 {
            return Err(ScenarioError::Other(
                "smoother.method two_filter: fewer than two IMU samples in the forward span".into(),
            ));
        }
        let mut dts: Vec<f64> = last_dts.into();
        dts.sort_by(f64::total_cmp);
        let nominal_dt_s = dts[dts.len() / 2];
        let left = store.len() - 1;
        Ok(ReversedImu { store, mirror_s, nominal_dt_s, left, later: None })
    }
}

impl ReversedImu {
    /// Stores the samples of `samples` (forward time order) inside
    /// [`t_first_s` − `tol_s`, `t_last_s` + `tol_s`], keeping at most `memory_bytes` of them in
    /// memory; `mirror_s` is S of τ = S − t. Fails on a read error of the input, a spill
    /// error, or fewer than two samples in the span.
    ///
    /// ```
    /// use ins_models::ImuIncrement;
    /// use nalgebra::Vector3;
    /// use scenarios::pipeline::reversed_imu::ReversedImu;
    /// use scenarios::ScenarioError;
    /// let samples = (1..=4).map(|i| ImuIncrement {
    ///     t_s: i as f64 * 0.5,
    ///     dt_s: 0.5,
    ///     dtheta_rad: Vector3::new(i as f64, 0.0, 0.0),
    ///     dvel_mps: Vector3::new(0.0, 0.0, -(i as f64)),
    /// });
    /// // Span [0.5, 2.0], S = 2.5; 16 bytes of memory: all but one sample spilled.
    /// let mut rev = ReversedImu::load(samples.map(Ok::<_, ScenarioError>), (0.5, 2.0), 1e-9, 2.5, 16).unwrap();
    /// assert_eq!(rev.len(), 3);
    /// assert_eq!(rev.nominal_dt_s(), 0.5);
    /// let first = rev.next_increment().unwrap().unwrap();
    /// // (1.5, 2.0] backwards: ends at τ = 2.5 − 1.5 = 1.0, Δθ negated, Δv unchanged.
    /// assert_eq!((first.t_s, first.dt_s, first.dtheta_rad.x, first.dvel_mps.z), (1.0, 0.5, -4.0, -4.0));
    /// assert_eq!(rev.next_increment().unwrap().unwrap().t_s, 1.5);
    /// assert_eq!(rev.next_increment().unwrap().unwrap().t_s, 2.0);
    /// assert!(rev.next_increment().is_none());
    /// ```
    pub fn load<E: Into<ScenarioError>>(
        samples: impl IntoIterator<Item = Result<ImuIncrement, E>>,
        (t_first_s, t_last_s): (f64, f64),
        tol_s: f64,
        mirror_s: f64,
        memory_bytes: usize,
    ) -> Result<Self, ScenarioError> {
        let mut kept = ForwardImu::new(t_first_s, tol_s, memory_bytes);
        for sample in samples {
            let sample = sample.map_err(Into::into)?;
            if sample.t_s > t_last_s + tol_s {
                break;
            }
            kept.push(&sample)?;
        }
        kept.reversed(mirror_s)
    }

    /// Reversed increments left to read.
    pub fn len(&self) -> usize {
        self.left
    }

    /// Whether every reversed increment was read.
    pub fn is_empty(&self) -> bool {
        self.left == 0
    }

    /// The median of the last 1000 forward intervals, the first reversed ones (s).
    pub fn nominal_dt_s(&self) -> f64 {
        self.nominal_dt_s
    }

    /// The next reversed increment (the first call gives increment 0, the end of the forward
    /// span), `None` after the last.
    pub fn next_increment(&mut self) -> Option<Result<ImuIncrement, ScenarioError>> {
        if self.left == 0 {
            return None;
        }
        // Reversed increment j = N − 1 − left from forward samples i = left − 1 and i + 1
        // (the latter read by the previous call).
        let i = self.left - 1;
        self.left -= 1;
        let next = match self.later {
            Some(r) => r,
            None => {
                let mut r = [0.0; RECORD_LEN];
                if let Err(e) = self.store.read(i + 1, &mut r) {
                    return Some(Err(spill(e)));
                }
                r
            }
        };
        let mut cur = [0.0; RECORD_LEN];
        if let Err(e) = self.store.read(i, &mut cur) {
            return Some(Err(spill(e)));
        }
        self.later = Some(cur);
        let (cur, next) = (decode(&cur), decode(&next));
        Some(Ok(ImuIncrement {
            t_s: mirror(self.mirror_s, cur.t_s),
            dt_s: next.t_s - cur.t_s,
            dtheta_rad: -next.dtheta_rad,
            dvel_mps: next.dvel_mps,
        }))
    }
}

impl Iterator for ReversedImu {
    type Item = Result<ImuIncrement, ScenarioError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_increment()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(i: usize) -> ImuIncrement {
        let t = 100.0 + i as f64 * 0.005 + 1e-4 * ((i * 7919) % 13) as f64;
        ImuIncrement {
            t_s: t,
            dt_s: 0.005,
            dtheta_rad: Vector3::new(i as f64 * 1e-3, -(i as f64), 0.5),
            dvel_mps: Vector3::new(1.0, i as f64 * 1e-2, -9.8),
        }
    }

    #[test]
    fn reversed_from_the_spill_file_equals_the_in_memory_reversal() {
        // 20 000 samples, 4 KiB in memory: 1.2 MiB spilled, read back in five 256 KiB blocks.
        let all: Vec<ImuIncrement> = (0..20_000).map(sample).collect();
        let span = (all[10].t_s, all[19_990].t_s);
        let s = span.0 + span.1;
        let inside: Vec<ImuIncrement> =
            all.iter().copied().filter(|x| x.t_s >= span.0 && x.t_s <= span.1).collect();
        let mut expected: Vec<ImuIncrement> = inside
            .windows(2)
            .map(|w| ImuIncrement {
                t_s: s - w[0].t_s,
                dt_s: w[1].t_s - w[0].t_s,
                dtheta_rad: -w[1].dtheta_rad,
                dvel_mps: w[1].dvel_mps,
            })
            .collect();
        expected.reverse();
        let mut dts: Vec<f64> = expected.iter().take(NOMINAL_DT_SAMPLES).map(|r| r.dt_s).collect();
        dts.sort_by(f64::total_cmp);
        let rev = ReversedImu::load(all.iter().copied().map(Ok::<_, ScenarioError>), span, 1e-9, s, 4096)
            .expect("stored");
        assert_eq!(rev.nominal_dt_s(), dts[dts.len() / 2]);
        assert_eq!(rev.len(), expected.len());
        let got: Vec<ImuIncrement> = rev.map(|r| r.expect("read back")).collect();
        assert_eq!(got.len(), expected.len());
        for (j, (g, e)) in got.iter().zip(&expected).enumerate() {
            assert_eq!(
                (g.t_s.to_bits(), g.dt_s.to_bits(), g.dtheta_rad, g.dvel_mps),
                (e.t_s.to_bits(), e.dt_s.to_bits(), e.dtheta_rad, e.dvel_mps),
                "increment {j}"
            );
        }
    }

    #[test]
    fn a_read_error_or_a_short_span_is_an_error() {
        let items =
            (0..5).map(
                |i| if i == 3 { Err(ScenarioError::Other("line 4: bad".into())) } else { Ok(sample(i)) },
            );
        let e = ReversedImu::load(items, (0.0, 1e9), 1e-9, 0.0, 16).err().expect("an error");
        assert!(e.to_string().contains("line 4: bad"), "{e}");
        let one = std::iter::once(Ok::<_, ScenarioError>(sample(0)));
        let e = ReversedImu::load(one, (0.0, 1e9), 1e-9, 0.0, 16).err().expect("an error");
        assert!(e.to_string().contains("fewer than two IMU samples"), "{e}");
    }
}
