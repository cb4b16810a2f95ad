//! File formats of `MODEL.md`: the input scene, the final-state output and the trace.

mod read;
mod write;

pub use read::{parse_scene, read_scene, read_trace, TraceReader, TraceStep};
pub use write::{format_disc_line, write_state, AtomicFile, TraceWriter};
