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

/// Log intensity of a pixel with flake light `acc` over the screen's `black` level.
#[inline]
pub fn log_level(black: f32, acc: f32, eps: f32) -> f32 {
    ((black + acc).min(1.0) + eps).ln()
}

/// Frame buffers of the renderer. `changed` lists the pixels whose log value may differ
/// from the previous frame (each once, in increasing order: the event camera then walks its
/// pixel state in memory order).
pub struct Renderer {
    width: usize,
    height: usize,
    black: f32,
    eps: f32,
    acc: Vec<f32>,
    pub log: Vec<f32>,
    touched: Vec<u32>,
    pub changed: Vec<u32>,
    /// One bit per pixel: changed in this frame (small enough to stay in cache).
    mark: Vec<u64>,
    /// `log` of a pixel without flake light, and of a saturated one.
    log_dark: f32,
    log_full: f32,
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
            mark: vec![0; n.div_ceil(64)],
            log_dark: log_level(black, 0.0, eps),
            log_full: log_level(black, 1.0, eps),
            wx: Vec::new(),
            wy: Vec::new(),
        }
    }

    /// Render `flakes` at time `t_s`: clears the previous frame's flakes, draws the new
    /// ones, updates `log` at every changed pixel and lists them in `changed`.
    pub fn render(&mut self, flakes: &[Flake], p: &SnowParams, t_s: f64) {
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
        // the marked pixels in increasing order; clears the marks for the next frame
        for (w, word) in self.mark.iter_mut().enumerate() {
            let mut bits = std::mem::take(word);
            while bits != 0 {
                self.changed.push((w as u32) << 6 | bits.trailing_zeros());
                bits &= bits - 1;
            }
        }
        let (black, eps) = (self.black, self.eps);
        for &i in &self.changed {
            let i = i as usize;
            let a = self.acc[i];
            // the two common levels without a logarithm (the same values: see the tests)
            self.log[i] = if a == 0.0 {
                self.log_dark
            } else if black + a >= 1.0 {
                self.log_full
            } else {
                log_level(black, a, eps)
            };
        }
    }

    #[inline]
    fn mark_changed(&mut self, i: u32) {
        self.mark[(i >> 6) as usize] |= 1u64 << (i & 63);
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

#[cfg(test)]
mod tests {
    use super::super::flakes;
    use super::*;
    use crate::events::SensorSize;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Every pixel's `log` is the formula's value (the shortcuts for dark and saturated
    /// pixels included), and `changed` is exactly the pixels lit now or in the frame
    /// before, in increasing order.
    #[test]
    fn log_and_changed_list_follow_the_definition() {
        let p = SnowParams {
            size: SensorSize::new(96, 64),
            ..SnowParams::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut fl: Vec<Flake> = (0..40)
            .map(|_| {
                let mut f = flakes::draw_flake(&mut rng, &p, false);
                flakes::place_anywhere(&mut rng, &mut f, &p);
                f.brightness = if f.x < 48.0 { 1.0 } else { 0.3 };
                f
            })
            .collect();
        let mut r = Renderer::new(&p);
        let mut lit_before = vec![false; 96 * 64];
        let (mut saturated, mut partial) = (0, 0);
        for k in 0..6 {
            r.render(&fl, &p, k as f64 * 0.01);
            let lit: Vec<bool> = r.acc.iter().map(|&a| a != 0.0).collect();
            let want: Vec<u32> = (0..lit.len() as u32)
                .filter(|&i| lit[i as usize] || lit_before[i as usize])
                .collect();
            assert_eq!(r.changed, want, "frame {k}");
            for (i, (&l, &a)) in r.log.iter().zip(&r.acc).enumerate() {
                let direct = ((r.black + a).min(1.0) + r.eps).ln();
                assert_eq!(l.to_bits(), direct.to_bits(), "frame {k}, pixel {i}");
                saturated += (r.black + a >= 1.0) as usize;
                partial += (a > 0.0 && r.black + a < 1.0) as usize;
            }
            lit_before = lit;
            for f in fl.iter_mut() {
                f.x += 1.5;
                f.y += 2.0;
            }
        }
        // both shortcuts and the formula were exercised
        assert!(saturated > 0 && partial > 0, "{saturated} {partial}");
    }
}
