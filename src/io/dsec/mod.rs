//! DSEC sequences (uzh-rpg/DSEC): `events.h5` (Blosc), `rectify_map.h5`, frames,
//! timestamps, exposures, disparity. Windowed reads go through `ms_to_idx` and never load
//! the whole file. See `docs/dsec-io.md`.

mod blosc;
mod fastread;
pub(crate) mod h5util;
pub(crate) mod h5write;
mod reader;
mod rectify;
pub mod report;
mod sequence;
mod writer;

pub use h5write::Compression;
pub(crate) use reader::check_fits;
pub use reader::{grow_to_fit, DsecEventFile, DsecSource, DsecSummary, DSEC_SENSOR};
pub use rectify::{read_rectify_map, rectify, write_rectify_map, RectifyMap};
pub use sequence::{read_disparity_png, DsecSequence, Exposure};
pub use writer::{DsecWriteOptions, DsecWriter};

/// Decode one Blosc 1 buffer (a chunk as stored in the file) into exactly `dest.len()`
/// bytes; an error for a buffer that is not valid. Exposed for the fuzz targets.
#[doc(hidden)]
pub use blosc::decode as blosc_decode;
