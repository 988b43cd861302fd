//! Driving-scene generator hot paths: one event-view step (307 200 rays + shading + log)
//! and one 1440 x 1080 frame render.

#[path = "common/report.rs"]
mod report;
use criterion::{criterion_group, criterion_main, Criterion};
use snowkey::simulate::scene::render::View;
use snowkey::simulate::scene::{SceneConfig, SceneSetup};

fn scene(c: &mut Criterion) {
    for night in [false, true] {
        let setup = SceneSetup::new(&SceneConfig {
            night,
            ..SceneConfig::default()
        })
        .expect("default config is valid");
        let tag = if night { "night" } else { "day" };
        let ev = View::event_raw(&setup.calibration);
        let mut log = vec![0f32; ev.width * ev.height];
        let mut s = 0.1f32;
        c.bench_function(&format!("scene_event_step_{tag}"), |b| {
            b.iter(|| {
                s += 0.001;
                setup.model.render_log_luma(&ev, s, 1e-3, &mut log);
            })
        });
        let fv = View::frame_rect1(&setup.calibration);
        let mut rgb = vec![[0f32; 3]; fv.width * fv.height];
        c.bench_function(&format!("scene_frame_{tag}"), |b| {
            b.iter(|| setup.model.accumulate_rgb(&fv, 0.3, 1.0, &mut rgb))
        });
    }
}

criterion_group! {
    name = benches;
    config = report::criterion().sample_size(10);
    targets = scene
}
criterion_main!(benches);
