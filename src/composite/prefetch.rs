//! Cache hints for the compositor's hot loops. They change when data arrive in cache,
//! never what is computed.

use crate::events::Events;

/// Bring the cache line of `v` into L1 (data needed within a few iterations).
#[inline(always)]
pub(super) fn prefetch<T>(v: &T) {
    hint::<false, T>(v)
}

#[inline(always)]
fn hint<const L2: bool, T>(v: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch never faults and has no architectural effect.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0, _MM_HINT_T1};
        let p = v as *const T as *const i8;
        if L2 {
            _mm_prefetch::<_MM_HINT_T1>(p)
        } else {
            _mm_prefetch::<_MM_HINT_T0>(p)
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}

/// The input columns of the events a loop will read next, fetched into L2 while it works
/// on the current ones: call [`Ahead::touch`] with `q = 0, 1, 2, ...`, once per iteration;
/// it asks for one line per 64 bytes of each column.
pub(super) struct Ahead<'a> {
    x: &'a [u16],
    y: &'a [u16],
    t: &'a [i64],
    p: &'a [u8],
}

impl<'a> Ahead<'a> {
    /// `ev[r]`, clipped to `ev`.
    pub fn of(ev: &'a Events, r: std::ops::Range<usize>) -> Self {
        let r = r.start.min(ev.len())..r.end.min(ev.len());
        Self {
            x: &ev.x[r.clone()],
            y: &ev.y[r.clone()],
            t: &ev.t[r.clone()],
            p: &ev.p[r],
        }
    }

    #[inline(always)]
    pub fn touch(&self, q: usize) {
        if q % 8 == 0 && q < self.t.len() {
            hint::<true, _>(&self.t[q]);
            if q % 32 == 0 {
                hint::<true, _>(&self.x[q]);
                hint::<true, _>(&self.y[q]);
                if q % 64 == 0 {
                    hint::<true, _>(&self.p[q]);
                }
            }
        }
    }
}
