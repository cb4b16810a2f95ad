//! The exact engine's largest buffer, the discs, mapped straight from the kernel.
//!
//! Taken from the allocator, a 10^6-disc gas's 64 MB of discs came from memory the reader had
//! just freed (glibc serves a block that large from its heap when the heap has room), which
//! `alloc_zeroed` must clear: 33 ms of the lead alone before the team started (2026-12-25, the
//! 2-vCPU KVM guest), on every run, at every T. A fresh anonymous mapping is zero already and
//! no page of it is touched until written, so the start's workers, each laying out its own
//! block, fault its pages in side by side.

/// `len` values of `T` in an anonymous mapping of their own (in a vector under Miri, or off
/// Linux), asked to be backed by 2 MB pages: the engine reads discs at random, and with 4 KB
/// pages a scene past a few MB misses the TLB on most of them.
pub(super) struct Pages<T: Copy> {
    #[cfg(all(target_os = "linux", not(miri)))]
    ptr: std::ptr::NonNull<T>,
    #[cfg(all(target_os = "linux", not(miri)))]
    len: usize,
    #[cfg(not(all(target_os = "linux", not(miri))))]
    v: Vec<T>,
}

// SAFETY: the mapping is owned by the value, as a vector's buffer is by the vector: moving
// or sharing it between threads is moving or sharing `T`s.
unsafe impl<T: Copy + Send> Send for Pages<T> {}
// SAFETY: as above; a shared `Pages` hands out only shared references to its `T`s.
unsafe impl<T: Copy + Sync> Sync for Pages<T> {}

impl<T: Copy> Pages<T> {
    /// `len` values whose bytes are all zero.
    ///
    /// # Safety
    ///
    /// All-zero bytes must be a valid `T`.
    pub unsafe fn zeroed(len: usize) -> Self {
        #[cfg(all(target_os = "linux", not(miri)))]
        {
            let bytes = len
                .checked_mul(std::mem::size_of::<T>())
                .expect("a buffer that fits");
            if bytes == 0 {
                return Pages {
                    ptr: std::ptr::NonNull::dangling(),
                    len,
                };
            }
            // SAFETY: a fresh private anonymous mapping aliases nothing; its pages read as
            // zero, which the caller promises is a valid `T`, and page alignment is more than
            // any `T`'s.
            let p = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    bytes,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                    -1,
                    0,
                )
            };
            if p == libc::MAP_FAILED {
                std::alloc::handle_alloc_error(
                    std::alloc::Layout::array::<T>(len).expect("a buffer that fits"),
                );
            }
            // The 2 MB pages wholly inside the mapping.
            let (lo, hi) = (
                (p as usize).next_multiple_of(1 << 21),
                (p as usize + bytes) & !((1 << 21) - 1),
            );
            if hi > lo {
                // SAFETY: the range lies inside the mapping this function owns; MADV_HUGEPAGE
                // only changes how the kernel backs the pages, never their contents or who
                // may use them. A refusal (an old kernel, THP off) is harmless and ignored.
                unsafe {
                    libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
                }
            }
            Pages {
                ptr: std::ptr::NonNull::new(p.cast()).expect("mmap gives no null mapping"),
                len,
            }
        }
        #[cfg(not(all(target_os = "linux", not(miri))))]
        {
            // SAFETY: the caller's promise.
            let v = unsafe { super::zeroed(len) };
            Pages { v }
        }
    }

    /// The first element's address, made without a reference to the elements (see
    /// `SharedSlice::from_vec`).
    pub fn as_mut_ptr(&mut self) -> *mut T {
        #[cfg(all(target_os = "linux", not(miri)))]
        {
            self.ptr.as_ptr()
        }
        #[cfg(not(all(target_os = "linux", not(miri))))]
        {
            self.v.as_mut_ptr()
        }
    }

    /// The number of elements.
    pub fn len(&self) -> usize {
        #[cfg(all(target_os = "linux", not(miri)))]
        {
            self.len
        }
        #[cfg(not(all(target_os = "linux", not(miri))))]
        {
            self.v.len()
        }
    }
}

#[cfg(all(target_os = "linux", not(miri)))]
impl<T: Copy> Drop for Pages<T> {
    fn drop(&mut self) {
        let bytes = self.len * std::mem::size_of::<T>();
        if bytes > 0 {
            // SAFETY: the mapping is this value's, of `bytes` bytes, and no reference to its
            // elements outlives the value (`T: Copy`: nothing to drop in them).
            unsafe {
                libc::munmap(self.ptr.as_ptr().cast(), bytes);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Zero at first, written and read back at both ends, and empty buffers.
    #[test]
    fn pages_start_zero_and_keep_what_is_written() {
        for len in [0usize, 1, 1000, 300_000] {
            // SAFETY: all-zero bytes are a valid u64.
            let mut p = unsafe { Pages::<u64>::zeroed(len) };
            assert_eq!(p.len(), len);
            let at = p.as_mut_ptr();
            let mut at_ends = vec![0, len / 2, len.saturating_sub(1)];
            at_ends.dedup();
            for i in at_ends.into_iter().filter(|&i| i < len) {
                // SAFETY: `i < len`, and no reference to the elements exists.
                unsafe {
                    assert_eq!(*at.add(i), 0);
                    *at.add(i) = i as u64 + 7;
                    assert_eq!(*at.add(i), i as u64 + 7);
                }
            }
        }
    }
}
