//! K-way merge of time-sorted streams.

use super::Events;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Merge time-sorted streams into one sorted stream. Ties are broken by stream index,
/// then by position inside the stream, so the result is deterministic.
pub fn kmerge(streams: &[&Events]) -> Events {
    kmerge_by_index(streams).0
}

/// Like [`kmerge`], also returning for each output event the index of its source stream.
pub fn kmerge_by_index(streams: &[&Events]) -> (Events, Vec<u32>) {
    let total: usize = streams.iter().map(|s| s.len()).sum();
    let mut out = Events::with_capacity(total);
    let mut src = Vec::with_capacity(total);
    let mut pos = vec![0usize; streams.len()];
    let mut heap = BinaryHeap::with_capacity(streams.len());
    for (k, s) in streams.iter().enumerate() {
        if let Some(&t) = s.t.first() {
            heap.push(Reverse((t, k)));
        }
    }
    while let Some(Reverse((_, k))) = heap.pop() {
        let s = streams[k];
        let i = pos[k];
        // Drain this stream while it stays strictly ahead of the next candidate.
        let limit = heap.peek().map(|Reverse(top)| *top);
        let mut j = i;
        while j < s.len() {
            let cand = (s.t[j], k);
            if let Some(l) = limit {
                if cand > l {
                    break;
                }
            }
            out.push(s.x[j], s.y[j], s.t[j], s.p[j]);
            src.push(k as u32);
            j += 1;
        }
        pos[k] = j;
        if j < s.len() {
            heap.push(Reverse((s.t[j], k)));
        }
    }
    (out, src)
}
