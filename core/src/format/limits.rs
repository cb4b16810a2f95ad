//! The bounds every reader keeps, so that any input, endless or huge, ends in bounded memory:
//! beneath the line reader (`read.rs`) and the block reader (`bulk.rs`), which share them.

/// Longest line a scene or trace may have. A disc line is under 200 bytes even with every
/// number written to 17 digits; a longer line is not a scene (`/dev/zero`, a binary file).
pub const MAX_LINE: usize = 4096;

/// Most bytes of blank lines a scene may hold: an endless stream of newlines must end too.
pub(super) const MAX_BLANK: usize = 1 << 16;
