//! Materials and lighting: linear RGB radiance of a ray hit, day (sun, sky, building
//! shadows) or night (dark ambient, street lamps with glow, headlights, lit windows).

use super::geometry::*;
use super::raycast::{Hit, Surf, END_WALL_H};
use super::texture::*;

/// The light of one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lights {
    pub night: bool,
    /// Unit vector towards the sun (day).
    pub sun: V3,
    /// Headlight positions (night).
    pub headlights: [V3; 2],
    /// The rig's forward, right and down unit vectors (the beam's frame).
    pub rig: [V3; 3],
    /// Lamp heads relative to the view's origin, nearest first, for the glow (night).
    pub glow: [V3; GLOW_LAMPS],
    pub glow_count: usize,
}

/// At most this many lamps (the ones within 150 m along the street) add a halo.
pub const GLOW_LAMPS: usize = 8;

impl Lights {
    /// Fill the glow list for rays starting at `o` heading along `forward`.
    pub fn with_glow(mut self, street: &Street, o: V3, forward: V3) -> Self {
        let (z0, z1) = if forward.z >= 0.0 {
            (o.z, o.z + 150.0)
        } else {
            (o.z - 150.0, o.z)
        };
        self.glow_count = 0;
        for k in street.lamps_between(z0, z1) {
            if self.glow_count == GLOW_LAMPS {
                break;
            }
            let (_, hx, z) = street.lamp(k);
            self.glow[self.glow_count] = V3::new(hx, LAMP_HEAD_Y - 0.02, z).minus(o);
            self.glow_count += 1;
        }
        self
    }
}

const SUN_RGB: [f32; 3] = [1.25, 1.18, 1.05];
const SKY_AMB: [f32; 3] = [0.34, 0.37, 0.44];
const NIGHT_AMB: [f32; 3] = [0.006, 0.007, 0.011];
const LAMP_RGB: [f32; 3] = [36.0, 28.0, 17.0];
const LAMP_EMIT: [f32; 3] = [9.0, 7.6, 5.4];
const HEAD_RGB: [f32; 3] = [200.0, 200.0, 185.0];
const WINDOW_RGB: [f32; 3] = [0.55, 0.40, 0.22];

/// Pixel step of a view in world units per unit ray parameter: one pixel right (`ex`)
/// and down (`ey`). Used for the anisotropic box filter of the textures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    pub ex: V3,
    pub ey: V3,
}

/// Footprint widths along the world axes at a hit (ray differentials for a plane).
#[inline]
fn widths(fp: &Footprint, d: V3, hit: &Hit) -> V3 {
    let nd = hit.n.dot(d);
    let nd = if nd.abs() < 1e-4 { -1e-4 } else { nd };
    let f1 = fp.ex.minus(d.scale(hit.n.dot(fp.ex) / nd)).scale(hit.t);
    let f2 = fp.ey.minus(d.scale(hit.n.dot(fp.ey) / nd)).scale(hit.t);
    V3::new(
        f1.x.abs() + f2.x.abs(),
        f1.y.abs() + f2.y.abs(),
        f1.z.abs() + f2.z.abs(),
    )
}

/// Linear RGB radiance seen along the ray `o + t d` that produced `hit`.
pub fn radiance(street: &Street, lights: &Lights, d: V3, hit: &Hit, fp: &Footprint) -> [f32; 3] {
    let mut c = if hit.surf == Surf::Sky {
        sky(street, lights, d, fp)
    } else {
        let w = widths(fp, d, hit);
        let (albedo, emit) = material(street, lights, hit, w);
        let irr = irradiance(street, lights, hit);
        let c = add3(mul3(albedo, irr), emit);
        let dist = hit.t * d.len();
        aerial(lights, c, dist)
    };
    if lights.night {
        c = add3(c, glow(lights, d, hit.t));
    }
    c
}

fn aerial(lights: &Lights, c: [f32; 3], dist: f32) -> [f32; 3] {
    let f = 1.0 - (-dist / 700.0).exp();
    let haze = if lights.night {
        [0.006, 0.006, 0.008]
    } else {
        [0.70, 0.75, 0.82]
    };
    mix3(c, haze, f)
}

fn sky(street: &Street, lights: &Lights, d: V3, fp: &Footprint) -> [f32; 3] {
    let u = d.normalized();
    let e = u.y.max(0.0);
    let (horizon, zenith, cloud) = if lights.night {
        (
            [0.012, 0.009, 0.007],
            [0.0015, 0.002, 0.005],
            [0.009, 0.007, 0.006],
        )
    } else {
        ([0.78, 0.83, 0.90], [0.28, 0.45, 0.80], [0.93, 0.93, 0.95])
    };
    let base = mix3(horizon, zenith, e.sqrt());
    // clouds on a plane at infinity: a function of the direction only
    let h = e + 0.12;
    let (cu, cv) = (u.x / h, u.z / h);
    let fw = fp.ex.len().max(fp.ey.len()) / (d.len() * h * h);
    let n = fbm(cu * 0.9, cv * 0.9, street.key ^ 0x51ab, 1.0, 5, fw) + 0.5;
    let cover = ((n - 0.52) / 0.2).clamp(0.0, 1.0) * (e * 6.0).min(1.0);
    mix3(base, cloud, cover * 0.9)
}

/// Albedo and emission of the hit surface.
fn material(street: &Street, lights: &Lights, hit: &Hit, w: V3) -> ([f32; 3], [f32; 3]) {
    let p = hit.p;
    let none = [0.0; 3];
    match hit.surf {
        Surf::Road => (road(street, p, w), none),
        Surf::Sidewalk => (sidewalk(street, p, w), none),
        Surf::Curb => ([0.42, 0.42, 0.41], none),
        Surf::Wall { side, idx, facade } => {
            let b = &street.buildings[side as usize][idx as usize];
            if facade {
                facade_tex(lights, p.z - b.z0, p.y, w.z, w.y, b)
            } else {
                let n = fbm(p.x, p.y, b.key, 0.4, 3, w.x.max(w.y));
                (scale3(b.color, 0.8 * (1.0 + 0.3 * n)), none)
            }
        }
        Surf::EndWall => {
            let b = Building {
                z0: -1000.0,
                z1: 1000.0,
                facade_x: 0.0,
                height: END_WALL_H,
                color: [0.66, 0.60, 0.52],
                floor_h: 3.2,
                window_pitch: 2.6,
                key: street.key ^ 0xe2d,
            };
            facade_tex(lights, p.x + 1000.0, p.y, w.x, w.y, &b)
        }
        Surf::CarBody { side, idx } => (
            car_body(&street.cars[side as usize][idx as usize], hit, w),
            none,
        ),
        Surf::CarCabin { side, idx } => (
            car_cabin(&street.cars[side as usize][idx as usize], hit, w),
            none,
        ),
        Surf::LampPole => ([0.22, 0.23, 0.24], none),
        Surf::LampHead { lit, .. } => {
            if lit && lights.night {
                ([0.0; 3], LAMP_EMIT)
            } else if lit {
                ([0.75, 0.75, 0.72], none)
            } else {
                ([0.30, 0.31, 0.32], none)
            }
        }
        Surf::Sky => (none, none),
    }
}

fn road(street: &Street, p: V3, w: V3) -> [f32; 3] {
    let fw = w.x.max(w.z);
    let n = fbm(p.x, p.z, street.key, 0.7, 4, fw);
    let patches = fbm(p.x * 0.15, p.z * 0.15, street.key ^ 0x77, 1.0, 1, fw * 0.15);
    let track = {
        let dx = (p.x.abs() - 1.6).abs();
        let b = band(dx, 0.55, 1.05, w.x);
        -0.025 * b
    };
    let a = (0.14 + 0.09 * n + 0.05 * patches + track).max(0.03);
    let mut mark = band(p.x, -0.075, 0.075, w.x) * stripes(p.z, 9.0, 0.0, 3.0, w.z);
    mark = mark.max(band(p.x, EDGE_LINE_X - 0.075, EDGE_LINE_X + 0.075, w.x));
    mark = mark.max(band(p.x, -EDGE_LINE_X - 0.075, -EDGE_LINE_X + 0.075, w.x));
    if let Some(cz) = street.crosswalk_z {
        let zebra = band(p.z, cz, cz + 4.0, w.z)
            * stripes(p.x + 50.0, 1.0, 0.0, 0.5, w.x)
            * band(p.x, -CURB_X + 0.4, CURB_X - 0.4, w.x);
        let stop = band(p.z, cz - 1.5, cz - 1.1, w.z) * band(p.x, 0.1, EDGE_LINE_X - 0.1, w.x);
        mark = mark.max(zebra).max(stop);
    }
    let wear = 0.85 + 0.3 * fbm(p.x * 3.0, p.z * 3.0, street.key ^ 0x3, 1.0, 2, fw * 3.0);
    let g = a + (0.72 * wear - a) * mark;
    [g, g, g * 1.02]
}

fn sidewalk(street: &Street, p: V3, w: V3) -> [f32; 3] {
    let tile = 0.6;
    let (tx, tz) = (ffloor(p.x / tile) as i32, ffloor(p.z / tile) as i32);
    let var = (unit(hash2(tx, tz, street.key ^ 0x5d)) - 0.5) * (1.0 - w.x.max(w.z) / tile).max(0.0);
    let seam = stripes(p.x, tile, 0.0, 0.03, w.x).max(stripes(p.z, tile, 0.0, 0.03, w.z));
    let g = (0.36 + 0.08 * var) * (1.0 - 0.45 * seam);
    [g, g * 0.98, g * 0.95]
}

/// A façade in its own coordinates: `u` metres along the wall, `y` up.
fn facade_tex(
    lights: &Lights,
    u: f32,
    y: f32,
    wu: f32,
    wy: f32,
    b: &Building,
) -> ([f32; 3], [f32; 3]) {
    let n = fbm(u, y, b.key, 0.35, 3, wu.max(wy));
    let wall = scale3(b.color, 1.0 + 0.3 * n);
    let p = b.window_pitch;
    let (glass, win_id) = if y < b.floor_h {
        let g = stripes(u, 2.0 * p, 0.3 * p, 1.7 * p, wu) * band(y, 0.45, b.floor_h - 0.5, wy);
        (g, (ffloor(u / (2.0 * p)) as i32, 0))
    } else {
        let g = stripes(u, p, 0.25 * p, 0.75 * p, wu)
            * stripes(y, b.floor_h, 0.85, 2.2, wy)
            * band(y, b.floor_h, b.height - 0.9, wy);
        (g, (ffloor(u / p) as i32, ffloor(y / b.floor_h) as i32))
    };
    let cornice = band(y, b.height - 0.55, b.height - 0.3, wy);
    let wall = scale3(wall, 1.0 - 0.35 * cornice);
    let h = hash2(win_id.0, win_id.1, b.key);
    let glass_rgb = scale3([0.55, 0.65, 0.8], 0.08 + 0.08 * unit(h));
    let albedo = mix3(wall, glass_rgb, glass);
    let emit = if lights.night && unit(h.rotate_left(7)) < 0.42 {
        scale3(WINDOW_RGB, glass * (0.35 + 0.65 * unit(h.rotate_left(13))))
    } else {
        [0.0; 3]
    };
    (albedo, emit)
}

fn car_body(c: &Car, hit: &Hit, w: V3) -> [f32; 3] {
    let p = hit.p;
    let rocker = band(p.y, CAR_BODY_Y.0, CAR_BODY_Y.0 + 0.17, w.y);
    let mut a = mix3(c.color, [0.04, 0.04, 0.045], rocker);
    if hit.n.z.abs() > 0.5 {
        // front or back face: lights and the number plate
        let mid = 0.5 * (c.x0 + c.x1);
        let lamps = (band(p.x, c.x0 + 0.08, c.x0 + 0.4, w.x)
            + band(p.x, c.x1 - 0.4, c.x1 - 0.08, w.x))
            * band(p.y, 0.68, 0.84, w.y);
        let red = if hit.n.z < 0.0 {
            [0.55, 0.03, 0.02]
        } else {
            [0.8, 0.8, 0.75]
        };
        a = mix3(a, red, lamps);
        let plate = band(p.x, mid - 0.26, mid + 0.26, w.x) * band(p.y, 0.42, 0.55, w.y);
        a = mix3(a, [0.8, 0.8, 0.78], plate);
    }
    a
}

fn car_cabin(c: &Car, hit: &Hit, w: V3) -> [f32; 3] {
    if hit.n.y > 0.5 {
        return c.color;
    }
    let p = hit.p;
    let pil = 0.14;
    let gy = band(p.y, CAR_CABIN_Y.0 + 0.05, CAR_CABIN_Y.1 - 0.06, w.y);
    let g = if hit.n.x.abs() > 0.5 {
        let z0 = c.z0 + CAR_CABIN_INSET_Z + pil;
        let z1 = c.z1 - CAR_CABIN_INSET_Z * 0.7 - pil;
        let mid = 0.5 * (z0 + z1);
        (band(p.z, z0, mid - 0.05, w.z) + band(p.z, mid + 0.05, z1, w.z)) * gy
    } else {
        band(
            p.x,
            c.x0 + CAR_CABIN_INSET_X + pil,
            c.x1 - CAR_CABIN_INSET_X - pil,
            w.x,
        ) * gy
    };
    mix3(c.color, [0.03, 0.035, 0.045], g)
}

/// Irradiance at a hit (incoming light times 1/pi folded into the constants).
fn irradiance(street: &Street, lights: &Lights, hit: &Hit) -> [f32; 3] {
    let ao = ground_occlusion(street, hit);
    if !lights.night {
        let sky = scale3(SKY_AMB, (0.65 + 0.35 * hit.n.y) * ao);
        let ns = hit.n.dot(lights.sun).max(0.0);
        if ns <= 0.0 {
            return sky;
        }
        let lit = sun_visible(street, lights.sun, hit.p);
        return add3(sky, scale3(SUN_RGB, ns * lit));
    }
    let mut e = scale3(NIGHT_AMB, ao);
    let p = hit.p;
    for k in street.lamps_between(p.z - 45.0, p.z + 45.0) {
        let (_, hx, z) = street.lamp(k);
        let l = V3::new(hx, LAMP_HEAD_Y - 0.05, z).minus(p);
        let d2 = l.dot(l);
        let ln = l.scale(1.0 / d2.sqrt());
        let ndl = hit.n.dot(ln);
        // the lamp shines downwards: cosine lobe around -y
        let lobe = ln.y.max(0.0).powi(2);
        if ndl > 0.0 {
            e = add3(e, scale3(LAMP_RGB, ndl * lobe / (d2 + 0.5)));
        }
    }
    for pos in lights.headlights {
        let q = p.minus(pos);
        let f = q.dot(lights.rig[0]);
        if f <= 0.1 {
            continue;
        }
        let d2 = q.dot(q);
        let ndl = -hit.n.dot(q) / d2.sqrt();
        if ndl > 0.0 {
            let beam = low_beam(q.dot(lights.rig[1]) / f, q.dot(lights.rig[2]) / f);
            e = add3(e, scale3(HEAD_RGB, ndl * beam / (d2 + 1.0)));
        }
    }
    e
}

/// Low-beam intensity profile by the tangents of the horizontal (`a`) and downward
/// (`v`) angles from the beam axis: wide sideways, a sharp cut-off just above the axis.
#[inline]
fn low_beam(a: f32, v: f32) -> f32 {
    let side = (-(a * a) / (0.35 * 0.35)).exp();
    let cut = ((v + 0.03) / 0.02).clamp(0.0, 1.0);
    side * cut / (1.0 + (v * v) / (0.045 * 0.045))
}

/// Contact shadow of parked cars on the ground under and next to them.
fn ground_occlusion(street: &Street, hit: &Hit) -> f32 {
    if !matches!(hit.surf, Surf::Road | Surf::Sidewalk | Surf::Curb) {
        return 1.0;
    }
    let p = hit.p;
    let side = usize::from(p.x > 0.0);
    match car_near(street, side, p) {
        Some(dist) => 0.2 + 0.8 * (dist / 0.6).clamp(0.0, 1.0),
        None => 1.0,
    }
}

/// Distance in the ground plane from `p` to the nearest car footprint of `side`, if within 1 m.
fn car_near(street: &Street, side: usize, p: V3) -> Option<f32> {
    let list = &street.cars[side];
    let mut start = street.car_index[side].start(p.z - 1.0);
    while start < list.len() && list[start].z1 < p.z - 1.0 {
        start += 1;
    }
    let mut best: Option<f32> = None;
    for c in list[start..].iter().take(2) {
        let dx = (c.x0 - p.x).max(p.x - c.x1).max(0.0);
        let dz = (c.z0 - p.z).max(p.z - c.z1).max(0.0);
        let d = (dx * dx + dz * dz).sqrt();
        if d < 1.0 {
            best = Some(best.map_or(d, |b: f32| b.min(d)));
        }
    }
    best
}

/// 1 if the sun reaches `p`, 0 if a building of the sunward side or a parked car blocks it.
fn sun_visible(street: &Street, sun: V3, p: V3) -> f32 {
    // buildings on the side the sun comes from
    let side = usize::from(sun.x > 0.0);
    let sigma = if side == 0 { -1.0 } else { 1.0 };
    if sun.x.abs() > 1e-3 && sigma * p.x < FACADE_X {
        let rows = &street.buildings[side];
        let t0 = (sigma * FACADE_X - p.x) / sun.x;
        let i = street.building_index(side, p.z + sun.z * t0);
        if let Some(b) = rows.get(i) {
            let t = (sigma * b.facade_x - p.x) / sun.x;
            let y = p.y + sun.y * t;
            let z = p.z + sun.z * t;
            if y < b.height && z >= b.z0 - 1.0 && z < b.z1 + 1.0 {
                return 0.0;
            }
        }
    }
    // parked cars: the point where the sun ray crosses mid-body height
    if p.y < 0.5 && sun.y > 0.05 {
        let t = (0.75 - p.y) / sun.y;
        let q = p.at(sun, t);
        let s = usize::from(q.x > 0.0);
        if car_near(street, s, q) == Some(0.0) {
            return 0.0;
        }
    }
    1.0
}

/// Halo of the street lamps along the ray (scattering in the air), up to the hit.
fn glow(lights: &Lights, d: V3, t_hit: f32) -> [f32; 3] {
    let dl = d.len();
    let u = d.scale(1.0 / dl);
    let reach = if t_hit.is_finite() {
        t_hit * dl
    } else {
        f32::INFINITY
    };
    let mut g = 0.0;
    for l in &lights.glow[..lights.glow_count] {
        let s = l.dot(u);
        if s <= 0.5 || s > reach + 0.5 {
            continue;
        }
        let a2 = (l.dot(*l) - s * s).max(0.0) / (s * s);
        // a wide Lorentzian halo and a tight core (both in angle from the lamp)
        g += 0.25 / (1.0 + a2 * (1.0 / (0.018 * 0.018)))
            + 1.5 / (1.0 + a2 * (1.0 / (0.003 * 0.003))).powi(2);
    }
    scale3([1.0, 0.85, 0.6], g)
}

/// Relative luminance of linear RGB (Rec. 709).
#[inline]
pub fn luminance(c: [f32; 3]) -> f32 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

/// Linear -> 8-bit sRGB.
#[inline]
pub fn to_srgb8(v: f32) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}
