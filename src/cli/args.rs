//! The options of the command line's lab subcommands (clap's derive: each field's doc comment
//! is its help); `collide run` and `collide gen` take the core's (`collide::options`).

use clap::Args;
use collide_lab::render::{ColorBy, RenderJob};
use std::path::PathBuf;

/// Options of `collide render`.
#[derive(Args, Debug, Clone)]
pub(super) struct RenderArgs {
    /// Input scene (or --preset).
    pub(super) input: Option<PathBuf>,
    /// A generator preset instead of a file.
    #[arg(long, conflicts_with = "input")]
    pub(super) preset: Option<String>,
    /// Output folder for the frames and `run.gif`.
    #[arg(long)]
    pub(super) out: PathBuf,
    /// Frames in all (spread evenly over the run).
    #[arg(long, default_value_t = 20)]
    pub(super) frames: u64,
    /// Colour by speed or by nearly-touching component.
    #[arg(long, value_enum, default_value_t = ColorBy::Speed)]
    pub(super) color: ColorBy,
    /// Image side in pixels.
    #[arg(long, default_value_t = 800)]
    pub(super) size: u32,
    /// Override the number of steps.
    #[arg(long)]
    pub(super) steps: Option<u64>,
    /// Worker threads.
    #[arg(long, short = 't', default_value_t = 2)]
    pub(super) threads: usize,
}

impl RenderArgs {
    pub(super) fn job(&self) -> RenderJob {
        RenderJob {
            input: self.input.clone(),
            preset: self.preset.clone(),
            out: self.out.clone(),
            frames: self.frames,
            color: self.color,
            size: self.size,
            steps: self.steps,
            threads: self.threads,
        }
    }
}

/// Options of `collide chart`.
#[derive(Args, Debug)]
pub(super) struct ChartArgs {
    /// The CSV (comma-separated, a header row, no quoting).
    pub(super) csv: PathBuf,
    /// Column for x.
    #[arg(long)]
    pub(super) x: String,
    /// Column for y.
    #[arg(long)]
    pub(super) y: String,
    /// Column whose values name the lines.
    #[arg(long)]
    pub(super) series: Option<String>,
    /// Column whose values label each point (for trade-off charts whose points crowd).
    #[arg(long)]
    pub(super) labels: Option<String>,
    /// Draw the Pareto front over all points (lower x and lower y are better).
    #[arg(long)]
    pub(super) front: bool,
    /// Column with each point's y error (an error bar of plus and minus it).
    #[arg(long)]
    pub(super) yerr: Option<String>,
    /// Chart title.
    #[arg(long, default_value = "")]
    pub(super) title: String,
    /// Description of the x axis (default: the column's name).
    #[arg(long)]
    pub(super) xdesc: Option<String>,
    /// Description of the y axis (default: the column's name).
    #[arg(long)]
    pub(super) ydesc: Option<String>,
    /// Output PNG.
    #[arg(long)]
    pub(super) out: PathBuf,
    /// Logarithmic x axis.
    #[arg(long)]
    pub(super) logx: bool,
    /// Logarithmic y axis.
    #[arg(long)]
    pub(super) logy: bool,
    /// Points alone, without lines joining a series' points (a scatter of cases).
    #[arg(long)]
    pub(super) points: bool,
    /// Draw the line y = x (predicted against measured, say).
    #[arg(long)]
    pub(super) diagonal: bool,
}

/// Options of `collide topology`.
#[derive(Args, Debug, Clone)]
pub(super) struct TopologyArgs {
    /// Read the machine under DIR instead of this one: DIR/sys/devices/system/cpu/...,
    /// DIR/sys/devices/system/node/..., DIR/sys/fs/cgroup/..., DIR/proc/self/{status,cgroup}
    /// and DIR/proc/cpuinfo, in Linux's own layout (a copy of another machine's files).
    #[arg(long, value_name = "DIR")]
    pub(super) sysroot: Option<PathBuf>,
    /// One JSON object for scripts instead of the tree.
    #[arg(long)]
    pub(super) json: bool,
    /// The pinning whose plan to show: compact, spread, none, or a list of CPU ids.
    #[arg(long, default_value = "compact", allow_negative_numbers = true)]
    pub(super) pin: collide::team::Pinning,
    /// Workers of the plan (default: the team `collide run` would start here).
    #[arg(long, short = 't', allow_negative_numbers = true)]
    pub(super) threads: Option<usize>,
}
