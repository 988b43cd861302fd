//! Regenerates docs/img/snow_xyt.png, docs/img/snow_xyt_physics.png (the demo's snowfall
//! from physics) and docs/img/snow_contact_sheet.png (the demo's contact sheet)
//! (`cargo test --release --test simulate_plot -- --ignored`) and, in the normal test run,
//! checks that the plot can be drawn.

use plotters::prelude::*;
use snowkey::simulate::snow::Physics;
use snowkey::simulate::{simulate_snow_to_events, SnowParams};
use snowkey::{Events, Micros};

const W: u32 = 1280;
const H: u32 = 480;

fn draw(e: &Events, p: &SnowParams, rgb: &mut [u8]) -> Result<(), Box<dyn std::error::Error>> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| "font")?;
    let root = BitMapBackend::with_buffer(rgb, (W, H)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(770);
    let (sw, sh) = (p.size.width as i32, p.size.height as i32);
    let mut c = ChartBuilder::on(&left)
        .caption("events of 40-60 ms (ON red, OFF blue)", ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(0..sw, sh..0)?;
    c.configure_mesh()
        .disable_mesh()
        .x_desc("x [px]")
        .y_desc("y [px]")
        .draw()?;
    c.plotting_area().fill(&BLACK)?;
    let win = e.window_range(Micros(40_000), Micros(60_000));
    c.draw_series(win.map(|i| {
        let col = if e.p[i] == 1 {
            RED
        } else {
            RGBColor(60, 120, 255)
        };
        Pixel::new((e.x[i] as i32, e.y[i] as i32), col)
    }))?;
    let cw = 200u16;
    let (x0, y0) = (p.size.width / 2 - cw / 2, p.size.height / 2 - cw / 2);
    let mut c3 = ChartBuilder::on(&right)
        .caption(
            "x-y-t of a 200 x 200 crop (up: y, right axis: t 0-60 ms)",
            ("sans-serif", 18),
        )
        .margin(8)
        .build_cartesian_3d(x0 as f64..(x0 + cw) as f64, 0.0..cw as f64, 0.0..60.0)?;
    c3.with_projection(|mut pb| {
        pb.yaw = 0.9;
        pb.pitch = 0.25;
        pb.scale = 0.85;
        pb.into_matrix()
    });
    c3.configure_axes().max_light_lines(0).draw()?;
    let inside = |i: &usize| (x0..x0 + cw).contains(&e.x[*i]) && (y0..y0 + cw).contains(&e.y[*i]);
    c3.draw_series((0..e.len()).filter(inside).step_by(2).map(|i| {
        let col = if e.p[i] == 1 { RED } else { BLUE };
        let y_up = (y0 + cw - e.y[i]) as f64;
        Pixel::new((e.x[i] as f64, y_up, e.t[i] as f64 * 1e-3), col)
    }))?;
    root.present()?;
    Ok(())
}

/// The demo's snowfall (recipes/demo.toml): VGA, 1.2 mm/h, screen at 1.5 m.
fn demo_snow() -> SnowParams {
    SnowParams {
        size: snowkey::SensorSize::new(640, 480),
        duration: Micros(60_000),
        black_level: 0.01,
        physics: Some(Physics {
            rate_mm_h: 1.2,
            wind_m_s: 0.8,
            gust_m_s: 0.4,
            screen_m: 1.5,
            near_m: 0.25,
            aperture_mm: 4.0,
            ..Physics::default()
        }),
        ..SnowParams::default()
    }
}

fn plot() -> (Vec<u8>, usize) {
    plot_of(SnowParams {
        duration: Micros(60_000),
        ..SnowParams::default()
    })
}

fn plot_of(p: SnowParams) -> (Vec<u8>, usize) {
    let e = simulate_snow_to_events(&p).unwrap();
    let mut rgb = vec![0u8; (W * H * 3) as usize];
    draw(&e, &p, &mut rgb).unwrap();
    (rgb, e.len())
}

#[test]
fn the_plot_draws_events() {
    let (rgb, n) = plot();
    assert!(n > 100_000);
    let red = rgb
        .chunks(3)
        .filter(|c| c[0] == 255 && c[1] == 0 && c[2] == 0)
        .count();
    assert!(red > 1_000, "{red} red pixels");
}

#[test]
#[ignore = "writes docs/img/snow_xyt.png and docs/img/snow_xyt_physics.png"]
fn write_docs_plot() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/img");
    std::fs::create_dir_all(dir).unwrap();
    for (name, (rgb, _)) in [
        ("snow_xyt.png", plot()),
        ("snow_xyt_physics.png", plot_of(demo_snow())),
    ] {
        let img = image::RgbImage::from_raw(W, H, rgb).unwrap();
        img.save(format!("{dir}/{name}")).unwrap();
    }
}

#[test]
#[ignore = "generates the demo (minutes) and copies its contact sheet to docs/img"]
fn write_docs_contact_sheet() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = tempfile::tempdir().unwrap();
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_snowkey"))
        .args(["generate", &format!("{root}/recipes/demo.toml"), "--out"])
        .arg(out.path())
        .args(["--jobs", "2"])
        .status()
        .unwrap();
    assert!(st.success());
    std::fs::copy(
        out.path().join("stats/contact_sheet.png"),
        format!("{root}/docs/img/snow_contact_sheet.png"),
    )
    .unwrap();
}
