//! All integration tests in one binary (one link, one test process: the suite's build and run
//! time; docs/building.md). Run one file's tests with `cargo test --release --test it -- FILE::`.

mod composite_common;
mod dsec_common;
mod pipeline_common;
mod render_common;
mod stats_fixture;

mod augment_props;
mod calib_alignment;
mod calib_yaml;
mod composite_blocks;
mod composite_cli;
mod composite_props;
mod composite_reference;
mod decode_cli;
mod decode_fixtures;
mod decode_roundtrip;
mod dsec_errors;
mod dsec_inspect;
mod dsec_io;
mod dsec_ms_to_idx;
mod dsec_sequence;
mod eval_cli;
mod eval_desnow;
mod frame_cli;
mod frame_depth;
mod frame_haze;
mod frame_matte;
mod frame_onnx;
mod inspect_formats;
mod pipeline_dsec_layout;
mod pipeline_generate;
mod pipeline_lighting;
mod pipeline_onnx;
mod pipeline_recordings;
mod recipe_validate;
mod scene_calib;
mod scene_sequence;
mod simulate_cli;
mod simulate_plot;
mod simulate_snow;
mod simulate_snow_physics;
mod simulate_snowfall;
mod stats_dataset;
mod stats_mkfixture;
mod stats_render;
