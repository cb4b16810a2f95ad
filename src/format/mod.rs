//! File formats of `MODEL.md`: the input scene, the final-state output and the trace.

mod atomic;
mod bulk;
pub mod checkpoint;
mod course;
mod decimal;
mod fixed8;
mod limits;
mod par;
mod read;
mod write;

pub use atomic::{AtomicFile, remove_pending};
pub use fixed8::{format_disc_line, push_fixed8};
pub use read::{
    Lines, MAX_LINE, TraceReader, TraceStep, parse_scene, parse_scene_by_lines, read_scene,
    read_trace,
};
pub use write::{TraceFormat, TraceWriter, npy_header, state_text, stream_state, write_state};
