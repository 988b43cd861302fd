//! [`Prefetch`]: an [`EventSource`] read ahead on a thread of its own, so that decoding or
//! decompressing the next batches overlaps whatever the caller does with this one
//! (`snowkey composite`: reading the background and snow files while compositing).
//!
//! Batches go through a bounded channel (`depth` batches ahead) and their buffers come
//! back for reuse, so memory is `depth + 2` batches whatever the input's length and no
//! fresh pages are touched per batch once the buffers exist. The events, their order and
//! the errors are the source's own.

use super::{DecodeReport, EventSource, IoError};
use crate::events::{Events, SensorSize};
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender};
use std::thread::JoinHandle;

type Batch = Result<Option<Events>, IoError>;

/// Reads `src` ahead in batches of `batch` events on a thread of its own.
pub struct Prefetch {
    size: Option<SensorSize>,
    rx: Option<Receiver<Batch>>,
    free: Sender<Events>,
    /// The reader thread; it hands the source back when the input ended (or failed).
    thread: Option<JoinHandle<Box<dyn EventSource>>>,
    /// The source once the reader thread is done.
    src: Option<Box<dyn EventSource>>,
    /// The batch being handed out and how much of it was.
    cur: Events,
    cursor: usize,
    done: bool,
}

impl Prefetch {
    /// Start reading `src` (batches of `batch` events, up to `depth` ahead).
    pub fn new(mut src: Box<dyn EventSource>, batch: usize, depth: usize) -> Self {
        let size = src.sensor_size();
        let batch = batch.max(1);
        let (tx, rx) = sync_channel::<Batch>(depth.max(1));
        let (free, free_rx) = channel::<Events>();
        let thread = std::thread::Builder::new()
            .name("snowkey-prefetch".into())
            .spawn(move || {
                loop {
                    let mut b = free_rx.try_recv().unwrap_or_default();
                    let msg = match src.next_batch_into(batch, &mut b) {
                        Ok(true) => Ok(Some(b)),
                        Ok(false) => Ok(None),
                        Err(e) => Err(e),
                    };
                    let last = !matches!(msg, Ok(Some(_)));
                    // A closed channel: the consumer stopped reading.
                    if tx.send(msg).is_err() || last {
                        return src;
                    }
                }
            })
            .expect("cannot start a reader thread");
        Self {
            size,
            rx: Some(rx),
            free,
            thread: Some(thread),
            src: None,
            cur: Events::new(),
            cursor: 0,
            done: false,
        }
    }

    /// Take the source back from the finished reader thread.
    fn join(&mut self) {
        if let Some(t) = self.thread.take() {
            self.rx = None;
            match t.join() {
                Ok(src) => self.src = Some(src),
                Err(p) => std::panic::resume_unwind(p),
            }
        }
    }
}

impl EventSource for Prefetch {
    fn sensor_size(&self) -> Option<SensorSize> {
        self.size
    }

    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        let mut out = Events::new();
        Ok(self.next_batch_into(max, &mut out)?.then_some(out))
    }

    fn next_batch_into(&mut self, max: usize, out: &mut Events) -> Result<bool, IoError> {
        let max = max.max(1);
        loop {
            let left = self.cur.len() - self.cursor;
            if left > 0 {
                if self.cursor == 0 && left <= max {
                    // Hand the whole batch over; the caller's old buffer goes back.
                    std::mem::swap(out, &mut self.cur);
                    self.cur.clear();
                    let old = std::mem::take(&mut self.cur);
                    let _ = self.free.send(old);
                } else {
                    let end = self.cursor + left.min(max);
                    out.clear();
                    out.extend_from_range(&self.cur, self.cursor..end);
                    self.cursor = end;
                }
                return Ok(true);
            }
            // Everything of `cur` was handed out.
            self.cur.clear();
            self.cursor = 0;
            if self.done {
                out.clear();
                return Ok(false);
            }
            let msg = match &self.rx {
                Some(rx) => rx.recv().unwrap_or(Ok(None)),
                None => Ok(None),
            };
            match msg {
                Ok(Some(b)) => {
                    let old = std::mem::replace(&mut self.cur, b);
                    let _ = self.free.send(old);
                }
                Ok(None) => {
                    self.done = true;
                    self.join();
                }
                Err(e) => {
                    self.done = true;
                    self.join();
                    return Err(e);
                }
            }
        }
    }

    /// The source's count once the input was read to its end (0 before).
    fn dropped(&self) -> u64 {
        self.src.as_ref().map_or(0, |s| s.dropped())
    }

    /// The source's report once the input was read to its end (empty before).
    fn report(&self) -> DecodeReport {
        self.src.as_ref().map(|s| s.report()).unwrap_or_default()
    }
}

impl Drop for Prefetch {
    fn drop(&mut self) {
        // Closing the channel stops the reader after its current batch.
        self.rx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A source of `n` events in batches of at most `step`, failing at `fail_at` if set.
    struct Counting {
        next: usize,
        n: usize,
        step: usize,
        fail_at: Option<usize>,
    }

    impl EventSource for Counting {
        fn sensor_size(&self) -> Option<SensorSize> {
            Some(SensorSize::new(4, 4))
        }
        fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
            if self.fail_at.is_some_and(|f| self.next >= f) {
                return Err(IoError::os(
                    std::path::Path::new("counting"),
                    std::io::Error::other("boom"),
                ));
            }
            if self.next >= self.n {
                return Ok(None);
            }
            let end = (self.next + max.min(self.step)).min(self.n);
            let mut e = Events::new();
            for i in self.next..end {
                e.push((i % 4) as u16, 1, i as i64, (i % 2) as u8);
            }
            self.next = end;
            Ok(Some(e))
        }
    }

    fn source(n: usize, step: usize, fail_at: Option<usize>) -> Box<dyn EventSource> {
        Box::new(Counting {
            next: 0,
            n,
            step,
            fail_at,
        })
    }

    #[test]
    fn hands_out_the_same_events_in_any_batch_size() {
        for (batch, max) in [(7, 3), (3, 7), (100, 1000), (1, 1)] {
            let mut p = Prefetch::new(source(50, 5, None), batch, 2);
            assert_eq!(p.sensor_size(), Some(SensorSize::new(4, 4)));
            let mut b = Events::new();
            let mut t = Vec::new();
            while p.next_batch_into(max, &mut b).unwrap() {
                assert!(!b.is_empty() && b.len() <= max);
                t.extend_from_slice(&b.t);
            }
            assert_eq!(t, (0..50).collect::<Vec<i64>>(), "batch {batch}, max {max}");
            assert!(p.next_batch(max).unwrap().is_none());
        }
    }

    #[test]
    fn an_error_comes_after_the_events_before_it() {
        let mut p = Prefetch::new(source(50, 5, Some(20)), 5, 2);
        let mut n = 0;
        let err = loop {
            match p.next_batch(100) {
                Ok(Some(b)) => n += b.len(),
                Ok(None) => panic!("the error was lost"),
                Err(e) => break e,
            }
        };
        assert_eq!(n, 20);
        assert!(err.to_string().contains("counting"), "{err}");
        // Dropped early, the reader thread stops.
        drop(Prefetch::new(source(1 << 20, 5, None), 5, 1));
    }
}
