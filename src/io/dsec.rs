//! DSEC sequences: `events.h5` (Blosc), `rectify_map.h5`, frames, timestamps, exposures,
//! disparity. Windowed reads go through `ms_to_idx` and never load the whole file.
