//! Fixed-length `f64` records, appended in time order and read back in any order, kept in
//! memory up to a budget and spilled to an anonymous temporary file beyond it.
//!
//! A record is `len` little-endian `f64`s. The first [`RecordStore::memory_records`] records
//! stay in a `Vec<f64>`; the later ones go through a 256 KiB write buffer into a file made by
//! [`tempfile::tempfile`] (deleted by the operating system when the store is dropped) and are
//! read back with one seek and one `read_exact` each. Peak memory is the budget plus the
//! buffer, whatever the number of records.

use crate::SmootherError;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};

/// Default memory budget of one store (bytes) before it spills to a file.
pub const DEFAULT_MEMORY_BYTES: usize = 8 << 20;

/// Append-only store of fixed-length `f64` records.
pub struct RecordStore {
    record_len: usize,
    memory_records: usize,
    mem: Vec<f64>,
    file: Option<BufWriter<File>>,
    count: usize,
    bytes: Vec<u8>,
}

impl RecordStore {
    /// A store of records of `len` values keeping at most `memory_bytes` in memory.
    pub fn new(len: usize, memory_bytes: usize) -> Self {
        let memory_records = (memory_bytes / (8 * len.max(1))).max(1);
        Self { record_len: len, memory_records, mem: Vec::new(), file: None, count: 0, bytes: Vec::new() }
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
        let w = self.file.as_mut().ok_or_else(|| SmootherError::Spill("no spill file".into()))?;
        let f = w.get_mut();
        let offset = ((index - self.memory_records) * len * 8) as u64;
        f.seek(SeekFrom::Start(offset)).map_err(|e| SmootherError::Spill(e.to_string()))?;
        self.bytes.resize(len * 8, 0);
        f.read_exact(&mut self.bytes).map_err(|e| SmootherError::Spill(e.to_string()))?;
        for (o, c) in out.iter_mut().zip(self.bytes.chunks_exact(8)) {
            let mut b = [0u8; 8];
            b.copy_from_slice(c);
            *o = f64::from_le_bytes(b);
        }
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
    }
}
