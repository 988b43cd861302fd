//! Exact ray casting against the street: planes (road, sidewalk, curb, end wall), the
//! building rows (a walk over the blocks the ray passes), and boxes (cars, lamps) found
//! through z-sorted candidate lists. No acceleration structure beyond that is needed: the
//! street is one-dimensional.

use super::geometry::*;

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surf {
    Sky,
    Road,
    Sidewalk,
    Curb,
    /// A building wall: side (0 left, 1 right), index, `true` for the façade (street side).
    Wall {
        side: u8,
        idx: u32,
        facade: bool,
    },
    EndWall,
    CarBody {
        side: u8,
        idx: u32,
    },
    CarCabin {
        side: u8,
        idx: u32,
    },
    LampPole,
    /// Lamp head `k`; `lit` is true on its light-emitting underside.
    LampHead {
        k: i64,
        lit: bool,
    },
}

/// A ray hit: parameter `t` along the (unnormalised) direction, the point, the outward
/// normal and the surface. `t` is `+inf` for the sky.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub p: V3,
    pub n: V3,
    pub surf: Surf,
}

/// Height of the wall that closes the street at `Street::z_end` (above every building).
pub const END_WALL_H: f32 = 32.0;

struct Best {
    t: f32,
    n: V3,
    surf: Surf,
}

impl Best {
    #[inline]
    fn offer(&mut self, t: f32, n: V3, surf: Surf) {
        if t > 0.0 && t < self.t {
            self.t = t;
            self.n = n;
            self.surf = surf;
        }
    }
}

/// Cast one ray from `o` along `d` (any length, not zero).
pub fn cast(street: &Street, o: V3, d: V3) -> Hit {
    let mut best = Best {
        t: f32::INFINITY,
        n: V3::default(),
        surf: Surf::Sky,
    };
    let inv = inverse(d);
    ground(o, d, &mut best);
    end_wall(street, o, d, &mut best);
    for side in 0..2u8 {
        let sigma = if side == 0 { -1.0 } else { 1.0 };
        if sigma * d.x <= 0.0 {
            continue;
        }
        buildings(street, side, sigma, o, d, inv, &mut best);
        cars(street, side, sigma, o, d, inv, &mut best);
        lamps(street, sigma, o, d, inv, &mut best);
    }
    Hit {
        t: best.t,
        p: if best.t.is_finite() {
            o.at(d, best.t)
        } else {
            d
        },
        n: best.n,
        surf: best.surf,
    }
}

fn ground(o: V3, d: V3, best: &mut Best) {
    if d.y >= 0.0 {
        return;
    }
    let up = V3::new(0.0, 1.0, 0.0);
    let t_sw = (SIDEWALK_H - o.y) / d.y;
    let x_sw = o.x + d.x * t_sw;
    if x_sw.abs() >= CURB_X {
        best.offer(t_sw, up, Surf::Sidewalk);
        return;
    }
    let t_r = -o.y / d.y;
    let x_r = o.x + d.x * t_r;
    if x_r.abs() < CURB_X {
        best.offer(t_r, up, Surf::Road);
    } else {
        let s = x_r.signum();
        let t_c = (s * CURB_X - o.x) / d.x;
        best.offer(t_c, V3::new(-s, 0.0, 0.0), Surf::Curb);
    }
}

fn end_wall(street: &Street, o: V3, d: V3, best: &mut Best) {
    if d.z <= 0.0 {
        return;
    }
    let t = (street.z_end - o.z) / d.z;
    let y = o.y + d.y * t;
    if (0.0..END_WALL_H).contains(&y) {
        best.offer(t, V3::new(0.0, 0.0, -1.0), Surf::EndWall);
    }
}

/// t-interval of the ray inside `lo <= coord < hi` for origin `o` and inverse direction
/// `inv` (see [`inverse`]: never infinite, so no NaN arises).
#[inline]
fn slab(o: f32, inv: f32, lo: f32, hi: f32) -> (f32, f32) {
    let a = (lo - o) * inv;
    let b = (hi - o) * inv;
    if a < b {
        (a, b)
    } else {
        (b, a)
    }
}

/// Component-wise `1 / d`, with zero components replaced by a tiny number of the same
/// sign (the slab test then sees a huge but finite t, as for an almost parallel ray).
#[inline]
fn inverse(d: V3) -> V3 {
    let inv = |v: f32| {
        if v.abs() < 1e-20 {
            if v.is_sign_negative() {
                -1e20
            } else {
                1e20
            }
        } else {
            1.0 / v
        }
    };
    V3::new(inv(d.x), inv(d.y), inv(d.z))
}

/// Walk over the blocks of one side in the order the ray passes them.
fn buildings(street: &Street, side: u8, sigma: f32, o: V3, d: V3, inv: V3, best: &mut Best) {
    let rows = &street.buildings[side as usize];
    if rows.is_empty() {
        return;
    }
    let t_f = (sigma * FACADE_X - o.x) * inv.x;
    if t_f >= best.t {
        return;
    }
    let z_f = o.z + d.z * t_f;
    let mut i = street.building_index(side as usize, z_f) as isize;
    let step: isize = if d.z >= 0.0 { 1 } else { -1 };
    while i >= 0 && (i as usize) < rows.len() {
        let b = &rows[i as usize];
        let (ta, tb) = slab(o.z, inv.z, b.z0, b.z1);
        if ta >= best.t {
            return;
        }
        let t_x = (sigma * b.facade_x - o.x) * inv.x;
        let t_e = ta.max(t_x).max(t_f);
        if t_e < tb {
            let y = o.y + d.y * t_e;
            if y < 0.0 {
                return;
            }
            if y < b.height {
                let (n, facade) = if t_e == t_x {
                    (V3::new(-sigma, 0.0, 0.0), true)
                } else {
                    (V3::new(0.0, 0.0, -(step as f32)), false)
                };
                let surf = Surf::Wall {
                    side,
                    idx: i as u32,
                    facade,
                };
                best.offer(t_e, n, surf);
                return;
            }
            if d.y >= 0.0 && y >= street.max_height {
                return;
            }
        }
        if !tb.is_finite() {
            return;
        }
        i += step;
    }
}

/// Slab test of an axis-aligned box; returns the entry t and the normal of the entry face.
#[inline]
fn hit_box(o: V3, inv: V3, lo: V3, hi: V3) -> Option<(f32, V3)> {
    let (x0, x1) = slab(o.x, inv.x, lo.x, hi.x);
    let (y0, y1) = slab(o.y, inv.y, lo.y, hi.y);
    let (z0, z1) = slab(o.z, inv.z, lo.z, hi.z);
    let t_in = x0.max(y0).max(z0);
    let t_out = x1.min(y1).min(z1);
    if t_in > t_out || t_out <= 0.0 || t_in <= 0.0 {
        return None;
    }
    let n = if t_in == x0 {
        V3::new(-inv.x.signum(), 0.0, 0.0)
    } else if t_in == y0 {
        V3::new(0.0, -inv.y.signum(), 0.0)
    } else {
        V3::new(0.0, 0.0, -inv.z.signum())
    };
    Some((t_in, n))
}

fn cars(street: &Street, side: u8, sigma: f32, o: V3, d: V3, inv: V3, best: &mut Best) {
    let list = &street.cars[side as usize];
    let (lo, hi) = if sigma < 0.0 {
        (-PARK_X - 1.3, -PARK_X + 1.3)
    } else {
        (PARK_X - 1.3, PARK_X + 1.3)
    };
    let (tx0, tx1) = slab(o.x, inv.x, lo, hi);
    let (ty0, ty1) = slab(o.y, inv.y, 0.0, CAR_CABIN_Y.1);
    let t0 = tx0.max(ty0).max(0.0);
    let t1 = tx1.min(ty1).min(best.t);
    if t0 >= t1 {
        return;
    }
    let (za, zb) = {
        let a = o.z + d.z * t0;
        let b = o.z + d.z * t1;
        (a.min(b), a.max(b))
    };
    let start = street.car_index[side as usize].start(za);
    for (k, c) in list.iter().enumerate().skip(start) {
        if c.z0 > zb {
            break;
        }
        if c.z1 < za {
            continue;
        }
        let body = hit_box(
            o,
            inv,
            V3::new(c.x0, CAR_BODY_Y.0, c.z0),
            V3::new(c.x1, CAR_BODY_Y.1, c.z1),
        );
        if let Some((t, n)) = body {
            best.offer(
                t,
                n,
                Surf::CarBody {
                    side,
                    idx: k as u32,
                },
            );
        }
        let cabin = hit_box(
            o,
            inv,
            V3::new(
                c.x0 + CAR_CABIN_INSET_X,
                CAR_CABIN_Y.0,
                c.z0 + CAR_CABIN_INSET_Z,
            ),
            V3::new(
                c.x1 - CAR_CABIN_INSET_X,
                CAR_CABIN_Y.1,
                c.z1 - CAR_CABIN_INSET_Z * 0.7,
            ),
        );
        if let Some((t, n)) = cabin {
            best.offer(
                t,
                n,
                Surf::CarCabin {
                    side,
                    idx: k as u32,
                },
            );
        }
    }
}

fn lamps(street: &Street, sigma: f32, o: V3, d: V3, inv: V3, best: &mut Best) {
    let (lo, hi) = if sigma < 0.0 {
        (-LAMP_POLE_X - 0.1, -LAMP_HEAD_X + 0.4)
    } else {
        (LAMP_HEAD_X - 0.4, LAMP_POLE_X + 0.1)
    };
    let (tx0, tx1) = slab(o.x, inv.x, lo, hi);
    let (ty0, ty1) = slab(o.y, inv.y, 0.0, LAMP_HEAD_Y + 0.25);
    let t0 = tx0.max(ty0).max(0.0);
    let t1 = tx1.min(ty1).min(best.t);
    if t0 >= t1 {
        return;
    }
    let a = o.z + d.z * t0;
    let b = o.z + d.z * t1;
    for k in street.lamps_between(a.min(b) - 0.4, a.max(b) + 0.4) {
        let (px, hx, z) = street.lamp(k);
        if px.signum() != sigma {
            continue;
        }
        lamp_boxes(o, inv, px, hx, z, k, best);
    }
}

fn lamp_boxes(o: V3, inv: V3, px: f32, hx: f32, z: f32, k: i64, best: &mut Best) {
    let pole = hit_box(
        o,
        inv,
        V3::new(px - 0.08, 0.0, z - 0.08),
        V3::new(px + 0.08, LAMP_HEAD_Y + 0.22, z + 0.08),
    );
    if let Some((t, n)) = pole {
        best.offer(t, n, Surf::LampPole);
    }
    let arm = hit_box(
        o,
        inv,
        V3::new(px.min(hx), LAMP_HEAD_Y + 0.12, z - 0.05),
        V3::new(px.max(hx), LAMP_HEAD_Y + 0.2, z + 0.05),
    );
    if let Some((t, n)) = arm {
        best.offer(t, n, Surf::LampPole);
    }
    let head = hit_box(
        o,
        inv,
        V3::new(hx - 0.35, LAMP_HEAD_Y, z - 0.2),
        V3::new(hx + 0.35, LAMP_HEAD_Y + 0.18, z + 0.2),
    );
    if let Some((t, n)) = head {
        let lit = n.y < -0.5;
        best.offer(t, n, Surf::LampHead { k, lit });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn street() -> Street {
        generate_street(7, 0.0, 10.0)
    }

    #[test]
    fn looking_down_hits_the_road_at_the_right_distance() {
        let s = street();
        let o = V3::new(1.6, 1.4, 0.0);
        // x = 1.6 stays inside the edge lines (3.2 m), clear of the parked cars
        // (PARK_X 4.3 m minus at most 0.15 + 0.95 m): the road at z = 10 m, t = 1.
        let h = cast(&s, o, V3::new(0.0, -1.4, 10.0));
        assert_eq!(h.surf, Surf::Road);
        assert!((h.t - 1.0).abs() < 1e-5);
        assert!(h.p.y.abs() < 1e-4 && (h.p.z - 10.0).abs() < 1e-4);
    }

    #[test]
    fn looking_up_sees_the_sky() {
        let h = cast(&street(), V3::new(1.6, 1.4, 0.0), V3::new(0.0, 1.0, 0.05));
        assert_eq!(h.surf, Surf::Sky);
        assert!(h.t.is_infinite());
    }

    #[test]
    fn looking_sideways_hits_a_building_wall() {
        let s = street();
        // At a left lamp's z the nearest right-hand lamps are 24 m away; the ray rises
        // above the cars (1.45 m) before their line and below the lamp heads.
        let z = s.lamp_z0 + 2.0 * LAMP_SPACING;
        let h = cast(&s, V3::new(1.6, 1.4, z), V3::new(1.0, 0.3, 0.0));
        let idx = s.buildings[1]
            .iter()
            .position(|b| b.z0 <= z && z < b.z1)
            .unwrap();
        let b = &s.buildings[1][idx];
        let t = b.facade_x - 1.6;
        assert!(1.4 + 0.3 * t < b.height);
        assert_eq!(
            h.surf,
            Surf::Wall {
                side: 1,
                idx: idx as u32,
                facade: true
            }
        );
        assert!((h.t - t).abs() < 1e-4, "{h:?}, facade at t = {t}");
    }

    #[test]
    fn looking_straight_ahead_ends_at_the_end_wall_or_closer() {
        let s = street();
        let h = cast(&s, V3::new(1.6, 1.4, 0.0), V3::new(0.0, 0.0, 1.0));
        assert!(h.t <= s.z_end + 1e-3, "{h:?}");
    }

    #[test]
    fn box_normal_faces_the_ray() {
        let (t, n) = hit_box(
            V3::new(0.0, 0.0, 0.0),
            inverse(V3::new(0.0, 0.0, 1.0)),
            V3::new(-1.0, -1.0, 5.0),
            V3::new(1.0, 1.0, 6.0),
        )
        .unwrap();
        assert!((t - 5.0).abs() < 1e-6);
        assert_eq!(n, V3::new(0.0, 0.0, -1.0));
    }
}
