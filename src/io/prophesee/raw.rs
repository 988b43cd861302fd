//! Block-wise streaming over a RAW/DAT payload: read 1 MiB at a time, carry a partial word
//! to the next block, hand out batches of at most `max` events.

use crate::events::{Events, SensorSize};
use crate::io::{DecodeReport, EventSource, IoError};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Bytes read per block.
pub const BLOCK_BYTES: usize = 1 << 20;

/// A decoder of fixed-size words whose state carries across blocks.
pub trait WordDecoder: Send {
    /// Word size in bytes.
    const WORD: usize;
    /// Decode the whole words of `bytes` (its length is a multiple of `WORD`).
    fn decode_block(&mut self, bytes: &[u8], out: &mut Events);
    fn report(&self) -> &DecodeReport;
    fn report_mut(&mut self) -> &mut DecodeReport;
}

/// Streams events from a reader positioned at the first data byte.
pub struct BlockReader<D: WordDecoder> {
    path: PathBuf,
    reader: Box<dyn Read + Send>,
    decoder: D,
    size: SensorSize,
    buf: Vec<u8>,
    /// Bytes of an incomplete word carried from the previous block.
    carry: usize,
    pending: Events,
    cursor: usize,
    eof: bool,
    offset: u64,
    last_t: Option<i64>,
}

impl<D: WordDecoder> BlockReader<D> {
    /// `data_offset` is the file offset of the first byte `reader` yields (for messages).
    pub fn new(
        path: &Path,
        reader: Box<dyn Read + Send>,
        decoder: D,
        size: SensorSize,
        data_offset: u64,
    ) -> Self {
        Self {
            path: path.to_path_buf(),
            reader,
            decoder,
            size,
            buf: vec![0; BLOCK_BYTES],
            carry: 0,
            pending: Events::new(),
            cursor: 0,
            eof: false,
            offset: data_offset,
            last_t: None,
        }
    }

    pub fn notes_mut(&mut self) -> &mut Vec<String> {
        &mut self.decoder.report_mut().notes
    }

    /// Fill the buffer after the carried bytes; returns the number of valid bytes.
    fn fill(&mut self) -> Result<usize, IoError> {
        let mut n = self.carry;
        while n < self.buf.len() {
            match self.reader.read(&mut self.buf[n..]) {
                Ok(0) => {
                    self.eof = true;
                    break;
                }
                Ok(k) => n += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(IoError::os(&self.path, e)),
            }
        }
        Ok(n)
    }

    /// Count event times that go back (kept as decoded, openeb semantics).
    fn count_backwards(&mut self) {
        let t = &self.pending.t;
        if t.is_empty() {
            return;
        }
        let mut n = t.windows(2).filter(|w| w[1] < w[0]).count() as u64;
        if self.last_t.is_some_and(|l| t[0] < l) {
            n += 1;
        }
        self.last_t = t.last().copied();
        self.decoder.report_mut().backwards += n;
    }

    fn decode_next_block(&mut self) -> Result<(), IoError> {
        let n = self.fill()?;
        let whole = n - n % D::WORD;
        self.pending.clear();
        self.cursor = 0;
        self.decoder
            .decode_block(&self.buf[..whole], &mut self.pending);
        self.count_backwards();
        self.offset += whole as u64;
        let rest = n - whole;
        self.buf.copy_within(whole..n, 0);
        self.carry = rest;
        if self.eof && rest > 0 {
            let r = self.decoder.report_mut();
            r.truncated_bytes += rest as u64;
            r.notes.push(format!(
                "{}: the last {rest} byte(s) at byte {} do not form a whole {}-byte word \
                 (truncated recording); they were ignored",
                self.path.display(),
                self.offset,
                D::WORD
            ));
            self.carry = 0;
        }
        Ok(())
    }
}

impl<D: WordDecoder> EventSource for BlockReader<D> {
    fn sensor_size(&self) -> Option<SensorSize> {
        Some(self.size)
    }

    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        let max = max.max(1);
        loop {
            let left = self.pending.len() - self.cursor;
            if left > 0 {
                if self.cursor == 0 && left <= max {
                    self.cursor = 0;
                    return Ok(Some(std::mem::take(&mut self.pending)));
                }
                let end = self.cursor + left.min(max);
                let batch = self.pending.slice(self.cursor..end);
                self.cursor = end;
                return Ok(Some(batch));
            }
            if self.eof {
                return Ok(None);
            }
            self.decode_next_block()?;
        }
    }

    fn next_batch_into(&mut self, max: usize, out: &mut Events) -> Result<bool, IoError> {
        let max = max.max(1);
        loop {
            let left = self.pending.len() - self.cursor;
            if left > 0 {
                if self.cursor == 0 && left <= max {
                    // Ping-pong: `out`'s old buffers are decoded into next.
                    std::mem::swap(out, &mut self.pending);
                    self.pending.clear();
                    return Ok(true);
                }
                let end = self.cursor + left.min(max);
                out.clear();
                out.extend_from_range(&self.pending, self.cursor..end);
                self.cursor = end;
                return Ok(true);
            }
            if self.eof {
                out.clear();
                return Ok(false);
            }
            self.decode_next_block()?;
        }
    }

    fn dropped(&self) -> u64 {
        self.decoder.report().dropped_outside + self.decoder.report().dropped_invalid
    }

    fn report(&self) -> DecodeReport {
        self.decoder.report().clone()
    }
}

/// Reserve room for `n` more events in all four arrays.
#[inline]
pub(crate) fn reserve(e: &mut Events, n: usize) {
    e.x.reserve(n);
    e.y.reserve(n);
    e.t.reserve(n);
    e.p.reserve(n);
}
