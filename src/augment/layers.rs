//! Streaming merge of density layers: each layer is its own time-sorted source (its own
//! offset into the recording), fed in batches; the merge emits in time order with ties by
//! (time, layer index, index in the layer), exactly like [`crate::events::kmerge`] over the
//! whole layers, whatever the batch sizes.

use crate::events::{kmerge, Events};

/// Streaming k-way merge of layer streams.
#[derive(Debug, Clone)]
pub struct LayerMerge {
    bufs: Vec<Events>,
    done: Vec<bool>,
    last: Vec<Option<i64>>,
}

impl LayerMerge {
    pub fn new(layers: usize) -> Self {
        Self {
            bufs: vec![Events::new(); layers],
            done: vec![false; layers],
            last: vec![None; layers],
        }
    }

    /// Append a time-sorted batch of layer `layer` (already mapped by `apply_layer`).
    pub fn push(&mut self, layer: usize, ev: &Events) {
        if let Some(&t) = ev.t.last() {
            self.last[layer] = Some(t);
        }
        self.bufs[layer].extend_from(ev);
    }

    /// Layer `layer` has no more events.
    pub fn finish(&mut self, layer: usize) {
        self.done[layer] = true;
    }

    /// Events that no future batch can precede, merged. An unfinished layer that has not
    /// delivered anything yet blocks everything.
    pub fn pop_ready(&mut self) -> Events {
        let mut horizon = i64::MAX;
        let mut all_done = true;
        for l in 0..self.bufs.len() {
            if !self.done[l] {
                all_done = false;
                match self.last[l] {
                    None => return Events::new(),
                    Some(t) => horizon = horizon.min(t),
                }
            }
        }
        // Strictly before the horizon (a layer may still deliver more at the horizon).
        let cut: Vec<usize> = self
            .bufs
            .iter()
            .map(|b| {
                if all_done {
                    b.len()
                } else {
                    b.t.partition_point(|&t| t < horizon)
                }
            })
            .collect();
        let parts: Vec<Events> = self
            .bufs
            .iter()
            .zip(&cut)
            .map(|(b, &c)| b.slice(0..c))
            .collect();
        for (b, &c) in self.bufs.iter_mut().zip(&cut) {
            b.retain_by_index(|i| i >= c);
        }
        let refs: Vec<&Events> = parts.iter().collect();
        kmerge(&refs)
    }

    /// Events still held.
    pub fn buffered(&self) -> usize {
        self.bufs.iter().map(|b| b.len()).sum()
    }
}
