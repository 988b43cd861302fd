//! The 3D street: a straight road along world +Z with lane marks and a crosswalk, raised
//! sidewalks, rows of buildings on both sides, parked cars, street lamps, and an end wall.
//!
//! World frame: X to the right, Y up, Z forward along the street, metres; the road surface
//! is the plane `y = 0`, its centre line `x = 0`. Everything here is generated once per
//! sequence from a seeded `ChaCha8Rng`; rendering then only reads it.

use super::texture::ffloor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A 3-vector of f32 (the ray caster's working precision: metres up to a few hundred).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct V3 {
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

impl V3 {
    #[inline]
    pub const fn new(x: f32, y: f32, z: f32) -> Self {
        Self { x, y, z }
    }
    #[inline]
    pub fn dot(self, o: V3) -> f32 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline]
    pub fn len(self) -> f32 {
        self.dot(self).sqrt()
    }
    #[inline]
    pub fn scale(self, s: f32) -> V3 {
        V3::new(self.x * s, self.y * s, self.z * s)
    }
    #[inline]
    pub fn plus(self, o: V3) -> V3 {
        V3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
    #[inline]
    pub fn minus(self, o: V3) -> V3 {
        V3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
    #[inline]
    pub fn normalized(self) -> V3 {
        let l = self.len();
        if l > 0.0 {
            self.scale(1.0 / l)
        } else {
            self
        }
    }
    /// Point along a ray: `self + d * t`.
    #[inline]
    pub fn at(self, d: V3, t: f32) -> V3 {
        V3::new(self.x + d.x * t, self.y + d.y * t, self.z + d.z * t)
    }
}

/// Half-width of the carriageway (the curb line), metres.
pub const CURB_X: f32 = 5.4;
/// Distance of the solid edge lines from the centre line.
pub const EDGE_LINE_X: f32 = 3.2;
/// Height of the sidewalk above the road.
pub const SIDEWALK_H: f32 = 0.12;
/// Nearest façade line; each building adds its own setback.
pub const FACADE_X: f32 = 8.6;
/// Lateral centre of the parking strip (cars are centred here, both sides).
pub const PARK_X: f32 = 4.3;
/// Pole line of the street lamps and the lateral position of their heads.
pub const LAMP_POLE_X: f32 = 5.8;
pub const LAMP_HEAD_X: f32 = 4.4;
/// Height of the lamp head's light-emitting underside.
pub const LAMP_HEAD_Y: f32 = 6.0;
/// Lamps stand every `LAMP_SPACING` metres, alternating sides.
pub const LAMP_SPACING: f32 = 24.0;

/// One building: a half-infinite block behind its façade on one side of the street.
#[derive(Debug, Clone, PartialEq)]
pub struct Building {
    pub z0: f32,
    pub z1: f32,
    /// Lateral distance of the façade from the street centre (`FACADE_X + setback`).
    pub facade_x: f32,
    pub height: f32,
    /// Linear RGB albedo of the wall.
    pub color: [f32; 3],
    pub floor_h: f32,
    pub window_pitch: f32,
    /// Per-building texture key (window lighting, stains).
    pub key: u32,
}

/// A parked car: a body box and a cabin box (axis-aligned).
#[derive(Debug, Clone, PartialEq)]
pub struct Car {
    pub x0: f32,
    pub x1: f32,
    pub z0: f32,
    pub z1: f32,
    pub color: [f32; 3],
    pub key: u32,
}

/// Car body and cabin heights, metres.
pub const CAR_BODY_Y: (f32, f32) = (0.28, 0.95);
pub const CAR_CABIN_Y: (f32, f32) = (0.95, 1.45);
/// How far the cabin is inset from the body's front/back and sides.
pub const CAR_CABIN_INSET_Z: f32 = 0.9;
pub const CAR_CABIN_INSET_X: f32 = 0.1;

/// The whole street, generated from a seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Street {
    /// `buildings[0]` left (x < 0), `buildings[1]` right (x > 0); each sorted by `z0`,
    /// contiguous (`z1` of one is `z0` of the next) from `z_min` to `z_end`.
    pub buildings: [Vec<Building>; 2],
    /// Parked cars per side, sorted by `z0`, non-overlapping.
    pub cars: [Vec<Car>; 2],
    /// Longest car, for the candidate search.
    pub max_car_len: f32,
    /// The street ends at a wall across it at this z (a T-junction's far side).
    pub z_end: f32,
    pub z_min: f32,
    /// Lamp `k` stands at `z = lamp_z0 + k * LAMP_SPACING`, on the left for even k.
    pub lamp_z0: f32,
    /// Start of the zebra crossing (4 m long), if any.
    pub crosswalk_z: Option<f32>,
    /// Texture key of the whole street (noise offsets).
    pub key: u32,
    /// Tallest building (the ray walk stops above it).
    pub max_height: f32,
    /// O(1) z look-ups into `buildings` and `cars`, per side.
    pub building_index: [ZIndex; 2],
    pub car_index: [ZIndex; 2],
}

/// Bucketed look-up over z-sorted, non-overlapping intervals: `first[k]` is the first
/// interval whose end lies beyond the start of bucket `k`.
#[derive(Debug, Clone, PartialEq)]
pub struct ZIndex {
    z0: f32,
    inv_cell: f32,
    first: Vec<u32>,
}

impl ZIndex {
    pub fn new(ends: &[f32], z0: f32, z1: f32, cell: f32) -> Self {
        let n = (((z1 - z0) / cell).ceil().max(1.0)) as usize + 1;
        let mut first = Vec::with_capacity(n);
        let mut i = 0usize;
        for k in 0..n {
            let z = z0 + k as f32 * cell;
            while i < ends.len() && ends[i] <= z {
                i += 1;
            }
            first.push(i as u32);
        }
        Self {
            z0,
            inv_cell: 1.0 / cell,
            first,
        }
    }

    /// An index no larger than that of the first interval ending after `z`.
    #[inline]
    pub fn start(&self, z: f32) -> usize {
        let k = (z - self.z0) * self.inv_cell;
        if k <= 0.0 || k.is_nan() {
            return 0;
        }
        let k = (k as usize).min(self.first.len() - 1);
        self.first[k] as usize
    }
}

/// Ranges of the street that must exist for a camera that drives from `z_start` over
/// `length` metres.
pub fn generate_street(seed: u64, z_start: f32, length: f32) -> Street {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let key: u32 = rng.random();
    let z_min = z_start - 40.0;
    let z_end = z_start + length + 420.0;
    let left = buildings_for_side(&mut rng, z_min, z_end);
    let right = buildings_for_side(&mut rng, z_min, z_end);
    let cl = cars_for_side(&mut rng, -1.0, z_min, z_end);
    let cr = cars_for_side(&mut rng, 1.0, z_min, z_end);
    let max_car_len = cl
        .iter()
        .chain(cr.iter())
        .map(|c| c.z1 - c.z0)
        .fold(0.0f32, f32::max);
    let max_height = left
        .iter()
        .chain(right.iter())
        .map(|b| b.height)
        .fold(0.0f32, f32::max);
    let lamp_z0 = z_min + rng.random_range(0.0..LAMP_SPACING);
    let crosswalk_z = if rng.random_bool(0.8) {
        Some(z_start + rng.random_range(14.0..(14.0 + length.max(1.0))))
    } else {
        None
    };
    let ends = |v: &[f32]| v.to_vec();
    let bz = |b: &[Building]| ends(&b.iter().map(|b| b.z1).collect::<Vec<_>>());
    let cz = |c: &[Car]| ends(&c.iter().map(|c| c.z1).collect::<Vec<_>>());
    let lo = z_min - 80.0;
    let building_index = [
        ZIndex::new(&bz(&left), lo, z_end + 40.0, 4.0),
        ZIndex::new(&bz(&right), lo, z_end + 40.0, 4.0),
    ];
    let car_index = [
        ZIndex::new(&cz(&cl), lo, z_end + 40.0, 4.0),
        ZIndex::new(&cz(&cr), lo, z_end + 40.0, 4.0),
    ];
    Street {
        building_index,
        car_index,
        buildings: [left, right],
        cars: [cl, cr],
        max_car_len,
        z_end,
        z_min,
        lamp_z0,
        crosswalk_z,
        key,
        max_height,
    }
}

fn buildings_for_side(rng: &mut ChaCha8Rng, z_min: f32, z_end: f32) -> Vec<Building> {
    let mut out = Vec::new();
    let mut z = z_min - 60.0;
    while z < z_end {
        let len = rng.random_range(9.0..26.0f32);
        let setback = if rng.random_bool(0.15) {
            rng.random_range(2.0..5.0f32)
        } else {
            rng.random_range(0.0..0.8f32)
        };
        let floors = rng.random_range(3..8u32) as f32;
        let floor_h = rng.random_range(2.9..3.5f32);
        let palette = [
            [0.62, 0.55, 0.45],
            [0.55, 0.52, 0.50],
            [0.70, 0.64, 0.52],
            [0.45, 0.38, 0.33],
            [0.60, 0.42, 0.32],
            [0.50, 0.55, 0.58],
            [0.75, 0.72, 0.66],
        ];
        let base = palette[rng.random_range(0..palette.len())];
        let tint = rng.random_range(0.8..1.1f32);
        out.push(Building {
            z0: z,
            z1: z + len,
            facade_x: FACADE_X + setback,
            height: floors * floor_h + rng.random_range(0.5..2.0f32),
            color: [base[0] * tint, base[1] * tint, base[2] * tint],
            floor_h,
            window_pitch: rng.random_range(2.2..3.2f32),
            key: rng.random(),
        });
        z += len;
    }
    out
}

fn cars_for_side(rng: &mut ChaCha8Rng, side: f32, z_min: f32, z_end: f32) -> Vec<Car> {
    let mut out = Vec::new();
    let mut z = z_min + rng.random_range(0.0..4.0f32);
    let palette = [
        [0.60, 0.05, 0.04],
        [0.05, 0.10, 0.35],
        [0.75, 0.75, 0.76],
        [0.03, 0.03, 0.03],
        [0.40, 0.42, 0.45],
        [0.85, 0.85, 0.82],
        [0.10, 0.30, 0.12],
        [0.70, 0.50, 0.10],
    ];
    while z < z_end - 30.0 {
        let len = rng.random_range(3.9..4.9f32);
        let width = rng.random_range(1.65..1.9f32);
        if rng.random_bool(0.8) {
            let xc = side * (PARK_X + rng.random_range(-0.15..0.15f32));
            out.push(Car {
                x0: xc - width / 2.0,
                x1: xc + width / 2.0,
                z0: z,
                z1: z + len,
                color: palette[rng.random_range(0..palette.len())],
                key: rng.random(),
            });
        }
        z += len + rng.random_range(0.8..3.5f32);
    }
    out
}

impl Street {
    /// Index of the building of `side` that contains `z` (clamped to the ends).
    #[inline]
    pub fn building_index(&self, side: usize, z: f32) -> usize {
        let b = &self.buildings[side];
        let mut i = self.building_index[side].start(z);
        while i < b.len() && b[i].z1 <= z {
            i += 1;
        }
        i.min(b.len().saturating_sub(1))
    }

    /// Position of lamp `k`: (pole x, head x) with sign of its side, and z.
    #[inline]
    pub fn lamp(&self, k: i64) -> (f32, f32, f32) {
        let s = if k.rem_euclid(2) == 0 { -1.0 } else { 1.0 };
        let z = self.lamp_z0 + k as f32 * LAMP_SPACING;
        (s * LAMP_POLE_X, s * LAMP_HEAD_X, z)
    }

    /// Range of lamp indices whose z lies within `[z0, z1]` (inclusive, may be empty).
    #[inline]
    pub fn lamps_between(&self, z0: f32, z1: f32) -> std::ops::RangeInclusive<i64> {
        let a = -(ffloor(-(z0 - self.lamp_z0) / LAMP_SPACING) as i64);
        let b = ffloor((z1 - self.lamp_z0) / LAMP_SPACING) as i64;
        a..=b
    }
}

/// Where the car-mounted rig is at time `s` seconds after the start of the sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position of the event camera (camRect0 origin) in the world.
    pub origin: V3,
    /// Heading (yaw) in radians; positive turns towards +X (to the right).
    pub yaw: f32,
    /// Pitch of the rig, radians, positive looking down.
    pub pitch: f32,
}

/// Constant-speed drive with a constant yaw rate (a slight turn).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    pub start: V3,
    pub speed_mps: f32,
    /// Heading change over the whole sequence, radians (positive turns right).
    pub turn_rad: f32,
    pub duration_s: f32,
    pub pitch: f32,
}

impl Trajectory {
    /// Pose at `s` seconds: yaw grows linearly, the position integrates the heading
    /// (exactly, for a constant yaw rate).
    pub fn pose(&self, s: f32) -> Pose {
        let rate = if self.duration_s > 0.0 {
            self.turn_rad / self.duration_s
        } else {
            0.0
        };
        let yaw = rate * s;
        let (dx, dz) = if rate.abs() < 1e-9 {
            (0.0, self.speed_mps * s)
        } else {
            let r = self.speed_mps / rate;
            (r * (1.0 - yaw.cos()), r * yaw.sin())
        };
        Pose {
            origin: V3::new(self.start.x + dx, self.start.y, self.start.z + dz),
            yaw,
            pitch: self.pitch,
        }
    }
}

/// Row-major 3x3 rotation in f32, applied to ray directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rot3(pub [[f32; 3]; 3]);

impl Rot3 {
    #[inline]
    pub fn apply(&self, v: V3) -> V3 {
        let m = &self.0;
        V3::new(
            m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
            m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z,
        )
    }
}

impl Pose {
    /// Rotation taking camRect0 coordinates (x right, y down, z forward) to the world.
    pub fn world_from_rect0(&self) -> Rot3 {
        let (sy, cy) = (self.yaw as f64).sin_cos();
        let (sp, cp) = (self.pitch as f64).sin_cos();
        // camera -> level rig: flip y (down -> up), then pitch about x (looking down for
        // positive pitch), then yaw about world y (positive yaw turns towards +X).
        let flip = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        let pitch = [[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]];
        let yaw = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
        let m = mul3(&yaw, &mul3(&pitch, &flip));
        let mut r = [[0.0f32; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r[i][j] = m[i][j] as f32;
            }
        }
        Rot3(r)
    }
}

fn mul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}
