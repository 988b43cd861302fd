//! The memory pages behind large event columns.
//!
//! A column of tens of millions of events that is written once (a compositor output, the
//! snow held for a composite) spends a large part of its first pass in page faults: one
//! per 4 KiB page. [`advise_huge`] asks Linux for transparent huge pages over a vector's
//! capacity (2 MiB pages, 512 times fewer faults) when the system leaves that to the
//! program (`/sys/kernel/mm/transparent_hugepage/enabled` = `madvise`). It is a hint: the
//! contents and every result are the same with or without it.

/// Columns smaller than this are left alone (a huge page would not fit inside them).
const MIN_BYTES: usize = 4 << 20;
const HUGE_PAGE: usize = 2 << 20;

/// Ask for huge pages over the whole 2 MiB-aligned part of `v`'s allocation.
pub fn advise_huge<T>(v: &Vec<T>) {
    let bytes = v.capacity() * std::mem::size_of::<T>();
    if bytes < MIN_BYTES {
        return;
    }
    let start = v.as_ptr() as usize;
    let first = start.next_multiple_of(HUGE_PAGE);
    let end = (start + bytes) / HUGE_PAGE * HUGE_PAGE;
    if end <= first {
        return;
    }
    #[cfg(target_os = "linux")]
    // SAFETY: the range lies inside the vector's own allocation; MADV_HUGEPAGE changes how
    // the kernel backs the pages, never their contents. A failure (no THP) is ignored.
    unsafe {
        libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advice_leaves_contents_alone() {
        let mut v: Vec<u64> = Vec::with_capacity(3 << 20);
        advise_huge(&v);
        v.extend((0..3u64 << 20).map(|i| i * 7));
        assert!(v.iter().enumerate().all(|(i, &x)| x == i as u64 * 7));
        let small: Vec<u8> = vec![1; 100];
        advise_huge(&small);
        assert_eq!(small, vec![1; 100]);
    }
}
