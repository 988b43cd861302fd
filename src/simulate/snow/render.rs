//! Rendering flakes over a black screen as log intensity, tracking which pixels change.
//!
//! A flake is a Gaussian blob: `sigma^2 = r^2 / 2 + blur^2 + PIXEL_SIGMA^2` with `r` its
//! radius on the sensor and `blur` the defocus blur of its depth; its peak is
//! `brightness * (r^2 / 2) / sigma^2`, so blur spreads a flake's light without adding to it.
//! Intensities add and are clipped to 1; the screen itself has `black_level`.

use super::flakes::Flake;
use super::SnowParams;

/// Spread of a point over one pixel, in pixels.
pub const PIXEL_SIGMA: f64 = 0.4;

/// Defocus blur (sigma, pixels) of a flake: `blur` at the nearest depth, 0 at the farthest.
pub fn defocus(f: &Flake, p: &SnowParams) -> f64 {
    let (d0, d1) = p.depth;
    if d1 <= d0 {
        return p.blur;
    }
    let s = ((1.0 / f.depth - 1.0 / d1) / (1.0 / d0 - 1.0 / d1)).clamp(0.0, 1.0);
    p.blur * s
}

/// Gaussian sigma of a flake on the sensor, pixels.
pub fn sigma(f: &Flake, p: &SnowParams) -> f64 {
    let r = f.radius_px();
    let b = defocus(f, p);
    (r * r / 2.0 + b * b + PIXEL_SIGMA * PIXEL_SIGMA).sqrt()
}

/// Frame buffers of the renderer. `changed` lists the pixels whose log value may differ
/// from the previous frame (each once).
pub struct Renderer {
    width: usize,
    height: usize,
    black: f32,
    eps: f32,
    acc: Vec<f32>,
    pub log: Vec<f32>,
    touched: Vec<u32>,
    pub changed: Vec<u32>,
    mark: Vec<u32>,
    frame: u32,
    wx: Vec<f32>,
    wy: Vec<f32>,
}

impl Renderer {
    pub fn new(p: &SnowParams) -> Self {
        let (width, height) = (p.size.width as usize, p.size.height as usize);
        let n = width * height;
        let black = p.black_level as f32;
        let eps = p.camera.log_eps;
        Self {
            width,
            height,
            black,
            eps,
            acc: vec![0.0; n],
            log: vec![(black + eps).ln(); n],
            touched: Vec::new(),
            changed: Vec::new(),
            mark: vec![u32::MAX; n],
            frame: 0,
            wx: Vec::new(),
            wy: Vec::new(),
        }
    }

    /// Render `flakes` at time `t_s`: clears the previous frame's flakes, draws the new
    /// ones, updates `log` at every changed pixel and lists them in `changed`.
    pub fn render(&mut self, flakes: &[Flake], p: &SnowParams, t_s: f64) {
        self.frame = self.frame.wrapping_add(1);
        self.changed.clear();
        let old = std::mem::take(&mut self.touched);
        for &i in &old {
            self.acc[i as usize] = 0.0;
            self.mark_changed(i);
        }
        self.touched = old;
        self.touched.clear();
        for f in flakes {
            self.draw(f, p, t_s);
        }
        let (black, eps) = (self.black, self.eps);
        for &i in &self.changed {
            let i = i as usize;
            self.log[i] = ((black + self.acc[i]).min(1.0) + eps).ln();
        }
    }

    #[inline]
    fn mark_changed(&mut self, i: u32) {
        if self.mark[i as usize] != self.frame {
            self.mark[i as usize] = self.frame;
            self.changed.push(i);
        }
    }

    fn draw(&mut self, f: &Flake, p: &SnowParams, t_s: f64) {
        let s = sigma(f, p);
        let r = f.radius_px();
        let peak = (f.brightness * (r * r / 2.0) / (s * s)) as f32;
        let (cx, cy) = f.centre(p, t_s);
        let reach = 3.0 * s;
        let x0 = ((cx - reach).floor().max(0.0)) as i64;
        let x1 = ((cx + reach).ceil().min(self.width as f64 - 1.0)) as i64;
        let y0 = ((cy - reach).floor().max(0.0)) as i64;
        let y1 = ((cy + reach).ceil().min(self.height as f64 - 1.0)) as i64;
        if x1 < x0 || y1 < y0 || peak <= 0.0 {
            return;
        }
        let k = -0.5 / (s * s);
        self.wx.clear();
        self.wx
            .extend((x0..=x1).map(|x| ((x as f64 - cx).powi(2) * k).exp() as f32));
        self.wy.clear();
        self.wy
            .extend((y0..=y1).map(|y| ((y as f64 - cy).powi(2) * k).exp() as f32 * peak));
        for (jy, y) in (y0..=y1).enumerate() {
            let wy = self.wy[jy];
            let row = y as usize * self.width;
            for (jx, x) in (x0..=x1).enumerate() {
                let v = wy * self.wx[jx];
                if v < 1e-4 {
                    continue;
                }
                let i = row + x as usize;
                if self.acc[i] == 0.0 {
                    self.touched.push(i as u32);
                }
                self.acc[i] += v;
                self.mark_changed(i as u32);
            }
        }
    }
}
