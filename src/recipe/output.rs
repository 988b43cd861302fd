//! `[output] compression`: the compression of the dataset's event files.

use super::raw::RawOutput;
use super::resolve::{Cx, R};
use crate::io::Compression;

impl Cx<'_> {
    /// `None` when the key is absent: each layout's default (EVSnow files gzip, which
    /// EVSnow's loader reads without plugins; DSEC `events.h5` [`Compression::DEFAULT`]).
    pub(super) fn compression(&self, o: &RawOutput) -> R<Option<Compression>> {
        let Some(c) = &o.compression else {
            return Ok(None);
        };
        c.get_ref()
            .parse()
            .map(Some)
            .map_err(|e: String| self.err(c.span(), "output.compression", e))
    }
}
