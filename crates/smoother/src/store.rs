//! Fixed-length `f64` records, appended in time order and read back in any order, kept in
//! memory up to a budget and spilled to an anonymous temporary file beyond it.
//!
//! A record is `len` little-endian `f64`s. The first [`RecordStore::memory_records`] records
//! stay in a `Vec<f64>`; the later ones go through a 256 KiB write buffer into a file made by
//! [`tempfile::tempfile`] (deleted by the operating system when the store is dropped) and are
//! read back a block of 256 KiB at a time (one seek and one `read_exact` per block, the block
//! ending at the record asked for when the reads go backwards, starting at it otherwise), so
//! that the backward pass and the full-rate outputs cost a few system calls per block rather
//! than three per record. Peak memory is the budget plus the two buffers, whatever the number
//! of records.

use crate::SmootherError;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};

/// Default memory budget of one store (bytes) before it spills to a file. 1 MiB: the
/// records of a run of a few minutes at a GNSS rate already exceed it, so that the peak memory
/// of a smoothed run is the same for a 15 min drive as for a 60 min one (with 8 MiB, the
/// stores of the 15 min / 200 Hz job stayed partly under it and the 60 min job's peak was
/// 4.5 MB (RTS) and 9 MB (two_filter) higher); the extra spill traffic is a few MB per store,
/// against the hundreds of MB of the full-rate records.
pub const DEFAULT_MEMORY_BYTES: usize = 1 << 20;

/// Size of the block of spilled records read back at once (bytes).
const READ_BLOCK_BYTES: usize = 256 << 10;

/// Append-only store of fixed-length `f64` records.
pub struct RecordStore {
    record_len: usize,
    memory_records: usize,
    mem: Vec<f64>,
    file: Option<BufWriter<File>>,
    count: usize,
    bytes: Vec<u8>,
    /// Spilled records read back: `cache_count` records from index `cache_first`.
    cache: Vec<f64>,
    cache_first: usize,
    cache_count: usize,
    /// The last index read (the direction of the reads).
    last_read: Option<usize>,
}

impl RecordStore {
    /// A store of records of `len` values keeping at most `memory_bytes` in memory.
    pub fn new(len: usize, memory_bytes: usize) -> Self {
        let memory_records = (memory_bytes / (8 * len.max(1))).max(1);
        Self {
            record_len: len,
            memory_records,
            mem: Vec::new(),
            file: None,
            count: 0,
            bytes: Vec::new(),
            cache: Vec::new(),
            cache_first: 0,
            cache_count: 0,
            last_read: None,
        }
    }

    /// Record length (values).
    pub fn record_len(&self) -> usize {
        self.record_len
    }

    /// Number of records kept in memory before spilling.
    pub fn memory_records(&self) -> usize {
        self.memory_records
    }

    /// Number of records stored.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Whether no record is stored.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Whether records were spilled to the temporary file.
    pub fn spilled(&self) -> bool {
        self.file.is_some()
    }

    /// Appends one record (`values.len()` must be the record length).
    pub fn push(&mut self, values: &[f64]) -> Result<(), SmootherError> {
        debug_assert_eq!(values.len(), self.record_len);
        if self.count < self.memory_records {
            self.mem.extend_from_slice(values);
        } else {
            if self.file.is_none() {
                let f = tempfile::tempfile().map_err(|e| SmootherError::Spill(e.to_string()))?;
                self.file = Some(BufWriter::with_capacity(256 << 10, f));
            }
            let w = self.file.as_mut().ok_or_else(|| SmootherError::Spill("no spill file".into()))?;
            self.bytes.clear();
            for v in values {
                self.bytes.extend_from_slice(&v.to_le_bytes());
            }
            w.write_all(&self.bytes).map_err(|e| SmootherError::Spill(e.to_string()))?;
        }
        self.count += 1;
        Ok(())
    }

    /// Flushes the spill buffer (call once after the last [`push`](Self::push)).
    pub fn flush(&mut self) -> Result<(), SmootherError> {
        if let Some(w) = self.file.as_mut() {
            w.flush().map_err(|e| SmootherError::Spill(e.to_string()))?;
        }
        Ok(())
    }

    /// Reads record `index` into `out` (length: the record length). Call
    /// [`flush`](Self::flush) after the last push first.
    pub fn read(&mut self, index: usize, out: &mut [f64]) -> Result<(), SmootherError> {
        if index >= self.count {
            return Err(SmootherError::Spill(format!("record {index} of {}", self.count)));
        }
        if index < self.memory_records {
            out.copy_from_slice(&self.mem[index * self.record_len..(index + 1) * self.record_len]);
            return Ok(());
        }
        let len = self.record_len;
        let backwards = self.last_read.is_some_and(|l| index < l);
        self.last_read = Some(index);
        if !(self.cache_first..self.cache_first + self.cache_count).contains(&index) {
            self.load_block(index, backwards)?;
        }
        let at = (index - self.cache_first) * len;
        out.copy_from_slice(&self.cache[at..at + len]);
        Ok(())
    }

    /// Reads the block of spilled records around `index` into the cache: ending at it when
    /// `backwards`, else starting at it.
    fn load_block(&mut self, index: usize, backwards: bool) -> Result<(), SmootherError> {
        let len = self.record_len;
        let block = (READ_BLOCK_BYTES / (8 * len)).max(1);
        let first =
            if backwards { (index + 1).saturating_sub(block).max(self.memory_records) } else { index };
        let last = (first + block).min(self.count);
        let w = self.file.as_mut().ok_or_else(|| SmootherError::Spill("no spill file".into()))?;
        let f = w.get_mut();
        let offset = ((first - self.memory_records) * len * 8) as u64;
        f.seek(SeekFrom::Start(offset)).map_err(|e| SmootherError::Spill(e.to_string()))?;
        self.bytes.resize((last - first) * len * 8, 0);
        f.read_exact(&mut self.bytes).map_err(|e| SmootherError::Spill(e.to_string()))?;
        self.cache.clear();
        self.cache.extend(self.bytes.chunks_exact(8).map(|c| {
            let mut b = [0u8; 8];
            b.copy_from_slice(c);
            f64::from_le_bytes(b)
        }));
        self.cache_first = first;
        self.cache_count = last - first;
        // Leave the cursor at the end for any later push.
        f.seek(SeekFrom::End(0)).map_err(|e| SmootherError::Spill(e.to_string()))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_through_memory_and_the_spill_file() {
        // 3 values a record, 2 records in memory, the rest spilled.
        let mut s = RecordStore::new(3, 48);
        assert_eq!(s.memory_records(), 2);
        for i in 0..10 {
            let v = i as f64;
            s.push(&[v, -v, v * 0.5]).unwrap();
        }
        s.flush().unwrap();
        assert!(s.spilled());
        let mut out = [0.0; 3];
        for i in (0..10).rev() {
            s.read(i, &mut out).unwrap();
            let v = i as f64;
            assert_eq!(out, [v, -v, v * 0.5]);
        }
        assert!(s.read(10, &mut out).is_err());
        // Forwards, backwards and jumping, with blocks of 2 records (records of 16 Ki values,
        // 128 KiB each, in a 256 KiB block).
        let len = 16 << 10;
        let mut s = RecordStore::new(len, 8 * len);
        let rec = |i: usize| vec![i as f64; len];
        for i in 0..9 {
            s.push(&rec(i)).unwrap();
        }
        s.flush().unwrap();
        let mut out = vec![0.0; len];
        for i in (0..9).chain((0..9).rev()).chain([4, 8, 1, 7, 2]) {
            s.read(i, &mut out).unwrap();
            assert_eq!(out, rec(i), "record {i}");
        }
    }
}
