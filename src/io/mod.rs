//! Readers and writers of event files and images. Each codec lives in its own module behind
//! [`EventSource`] / [`EventSink`]; [`open_events`] detects the format from content.

pub mod atomic;
pub mod csv;
pub mod detect;
mod dispatch;
pub mod dsec;
pub mod evsnow_h5;
pub mod images;
pub mod npy;
pub mod npy_header;
pub mod npz;
pub mod prophesee;

pub use dispatch::{
    create_sink, create_sink_with, open_bytes, open_events, read_all, Column, CsvHeader,
    CsvOptions, DecodeReport, Format, OpenOptions, TimeUnit,
};
pub use dsec::Compression;

use crate::events::{Events, SensorSize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of the io layer. Variants name the file and, where known, the object inside it.
#[derive(Debug, Error)]
pub enum IoError {
    #[error("{path}: {source}")]
    Os {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: HDF5 object `{object}`: {message}")]
    Hdf5 {
        path: PathBuf,
        object: String,
        message: String,
    },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error("{path}: at byte {offset}: {message}")]
    Corrupt {
        path: PathBuf,
        offset: u64,
        message: String,
    },
    #[error("{path}: {message}")]
    Unsupported { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Events {
        path: PathBuf,
        source: crate::events::EventsError,
    },
}

impl IoError {
    pub fn format(path: &Path, message: impl Into<String>) -> Self {
        IoError::Format {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
    pub fn os(path: &Path, source: std::io::Error) -> Self {
        IoError::Os {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// A streaming event reader. Call [`EventSource::sensor_size`] any time; call
/// [`EventSource::next_batch`] until it returns `Ok(None)`. Batches are time-sorted and
/// contiguous; memory is bounded by `max`.
pub trait EventSource: Send {
    /// The sensor size the file declares (or that was inferred / overridden), if any.
    fn sensor_size(&self) -> Option<SensorSize>;
    /// Next batch of at most `max` events, `Ok(None)` at the end of the stream.
    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError>;
    /// [`EventSource::next_batch`] into `out` (replacing its events), `Ok(false)` at the
    /// end. Sources that decode into buffers of their own swap them with `out`'s, so a
    /// caller that keeps passing the same `out` reuses two sets of pages instead of
    /// allocating (and faulting in) fresh ones per batch.
    fn next_batch_into(&mut self, max: usize, out: &mut Events) -> Result<bool, IoError> {
        match self.next_batch(max)? {
            Some(b) => {
                *out = b;
                Ok(true)
            }
            None => {
                out.clear();
                Ok(false)
            }
        }
    }
    /// Events dropped by documented, counted repairs so far (e.g. outside the geometry).
    fn dropped(&self) -> u64 {
        0
    }
    /// Counted repairs and notes so far (see [`DecodeReport`]).
    fn report(&self) -> DecodeReport {
        DecodeReport::default()
    }
    /// Counts and sums of the events not yet handed out, consuming them (`snowkey
    /// inspect`). Sources that can count without storing events (the parallel RAW
    /// readers) override it; the result is the same as adding every batch.
    fn summarize_rest(&mut self) -> Result<crate::events::EventSummary, IoError> {
        let mut s = crate::events::EventSummary::default();
        let mut b = Events::new();
        while self.next_batch_into(1 << 20, &mut b)? {
            s.add(&b);
        }
        Ok(s)
    }
}

/// A streaming event writer. Call [`EventSink::write`] with time-sorted batches, then
/// [`EventSink::finish`]; a sink that is dropped without `finish` leaves no output file.
pub trait EventSink {
    fn write(&mut self, events: &Events) -> Result<(), IoError>;
    fn finish(self: Box<Self>) -> Result<(), IoError>;
}
