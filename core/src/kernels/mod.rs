//! The phase kernels the step calls: move and the atomic counting sort (`binning`),
//! overlapping pairs once per step (`detect`), race-free resolution strategies behind one
//! trait ([`resolve`]). Each kernel that writes shared state without a lock is an `unsafe fn`
//! whose `# Safety` section says what its phase must give it.

pub(crate) mod binning;
pub(crate) mod detect;
pub mod resolve;
pub(crate) mod sums;
