//! Helpers shared by the unit tests.

/// A xorshift64 stream from `state` (not zero): random enough for test inputs, and the same
/// on every run and machine.
pub(crate) fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    }
}
