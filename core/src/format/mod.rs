//! File formats of `MODEL.md`: the input scene, the final-state output and the trace.

mod atomic;
mod bulk;
pub mod checkpoint;
mod course;
pub mod decimal;
pub mod destination;
mod fixed8;
mod limits;
mod par;
mod read;
pub mod split;
mod trace_read;
mod write;

pub use atomic::{AtomicFile, SharedFile, remove_pending};
pub use fixed8::{format_disc_line, push_fixed8};
pub use par::limit_threads as limit_io_threads;
pub use read::{Lines, MAX_LINE, TraceStep, parse_scene, parse_scene_by_lines, read_scene};
pub use trace_read::{TraceReader, read_trace};
pub use write::{
    TraceFormat, TraceWriter, block_bytes, block_text_len, frame_header, npy_header, state_text,
    stream_block_text, stream_state, trace_preamble, write_state,
};
