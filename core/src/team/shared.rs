//! A slice that several workers write through at once, each to parts it owns in the current
//! phase. Ownership is a property of the schedule, not of the type: every use is `unsafe` and
//! says in its `SAFETY:` comment which phase owns which indices.

use std::marker::PhantomData;

/// A raw view of a `&mut [T]` that can be shared between workers.
pub struct SharedSlice<'a, T> {
    ptr: *mut T,
    len: usize,
    _life: PhantomData<&'a mut [T]>,
}

// SAFETY: the view is a `&mut [T]` borrowed for `'a`, so moving it to another thread moves
// that borrow, which needs `T: Send`.
unsafe impl<T: Send> Send for SharedSlice<'_, T> {}
// SAFETY: shared between threads, the view lets each write the indices its phase owns (a `T`
// moved in from that thread: `T: Send`) and lets several read one index at once through
// `slice` and `get` (shared references to one `T` on several threads: `T: Sync`). That no two
// threads write, or write and read, one index in one phase is the callers' promise, stated at
// each unsafe call.
unsafe impl<T: Send + Sync> Sync for SharedSlice<'_, T> {}

impl<'a, T> SharedSlice<'a, T> {
    /// View `s` for the lifetime of the borrow.
    pub fn new(s: &'a mut [T]) -> Self {
        SharedSlice {
            ptr: s.as_mut_ptr(),
            len: s.len(),
            _life: PhantomData,
        }
    }

    /// View the elements of `v` for the lifetime of the borrow, through `Vec::as_mut_ptr`,
    /// which makes no reference to them: the vector may then still be read (`v[i]`, through a
    /// pointer to its header kept elsewhere) while the view lives, and the view's pointer stays
    /// valid under Stacked and Tree Borrows. [`SharedSlice::new`] derives its pointer from a
    /// `&mut [T]`, which a later read through the vector would invalidate.
    pub fn from_vec(v: &'a mut Vec<T>) -> Self {
        SharedSlice {
            len: v.len(),
            ptr: v.as_mut_ptr(),
            _life: PhantomData,
        }
    }

    /// View the `len` elements at `ptr` for `'a`, as [`SharedSlice::from_vec`] views a
    /// vector's, for a buffer of another owner.
    ///
    /// # Safety
    /// `ptr` is valid for reads and writes of `len` elements for `'a`, and nothing reaches
    /// them but through this view (and its copies) while it lives.
    pub unsafe fn from_raw_parts(ptr: *mut T, len: usize) -> Self {
        SharedSlice {
            ptr,
            len,
            _life: PhantomData,
        }
    }

    /// Length.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Read element `i`.
    ///
    /// # Safety
    /// `i < self.len()` (checked in debug builds only: these are the kernels' inner loops),
    /// and no other thread writes `i` in this phase.
    #[inline(always)]
    pub unsafe fn get(&self, i: usize) -> T
    where
        T: Copy,
    {
        debug_assert!(i < self.len);
        // SAFETY: in bounds and free of concurrent writes: the caller's contract.
        unsafe { *self.ptr.add(i) }
    }

    /// Write element `i`.
    ///
    /// # Safety
    /// `i < self.len()` (checked in debug builds only), and no other thread reads or writes
    /// `i` in this phase.
    #[inline(always)]
    pub unsafe fn set(&self, i: usize, v: T) {
        debug_assert!(i < self.len);
        // SAFETY: in bounds; the caller guarantees exclusive access to `i` in this phase.
        unsafe { *self.ptr.add(i) = v }
    }

    /// The address of element `i` (in bounds, checked in debug builds), for a prefetch: no
    /// reference is made, so it says nothing about who may touch the element.
    #[inline(always)]
    pub fn place(&self, i: usize) -> *const T {
        debug_assert!(i < self.len);
        self.ptr.wrapping_add(i)
    }

    /// A shared reference to element `i`.
    ///
    /// # Safety
    /// `i < self.len()` (checked in debug builds only), and no other thread writes `i` while
    /// the reference lives.
    #[inline(always)]
    pub unsafe fn at(&self, i: usize) -> &T {
        debug_assert!(i < self.len);
        // SAFETY: in bounds (checked in debug builds); the caller rules out concurrent writes.
        unsafe { &*self.ptr.add(i) }
    }

    /// A mutable reference to element `i`.
    ///
    /// # Safety
    /// `i < self.len()` (checked in debug builds only), and no other thread reads or writes
    /// `i`, and no other reference to it is used, while the reference lives.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn at_mut(&self, i: usize) -> &mut T {
        debug_assert!(i < self.len);
        // SAFETY: in bounds; the caller guarantees exclusive access to `i` while it lives.
        unsafe { &mut *self.ptr.add(i) }
    }

    /// A mutable sub-slice.
    ///
    /// # Safety
    /// No other thread touches `range` while the returned slice lives.
    #[inline]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn slice_mut(&self, range: std::ops::Range<usize>) -> &mut [T] {
        assert!(range.start <= range.end && range.end <= self.len);
        // SAFETY: bounds checked above; exclusivity is the caller's guarantee.
        unsafe {
            std::slice::from_raw_parts_mut(self.ptr.add(range.start), range.end - range.start)
        }
    }

    /// A shared sub-slice.
    ///
    /// # Safety
    /// No other thread writes `range` while the returned slice lives.
    #[inline]
    pub unsafe fn slice(&self, range: std::ops::Range<usize>) -> &[T] {
        assert!(range.start <= range.end && range.end <= self.len);
        // SAFETY: bounds checked above; the caller rules out concurrent writes.
        unsafe { std::slice::from_raw_parts(self.ptr.add(range.start), range.end - range.start) }
    }
}
