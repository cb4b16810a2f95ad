//! Starting the MPI job: initialising MPI once per process, the cores a rank may use, and the
//! scene and start state read on rank 0 and shared with every rank; and one verdict from a
//! result each rank reached alone.

use super::Comm;
use crate::error::{Error, Result};
use crate::team;
use std::cell::RefCell;

thread_local! {
    /// The MPI job of this process: initialised once, on the main thread, which is the thread
    /// that runs worker 0 of every team (MPI is initialised `Funneled`).
    pub(super) static JOB: RefCell<Option<(mpi::environment::Universe, Comm)>> = const { RefCell::new(None) };
}

/// The files a distributed run writes, every rank its part of each.
#[derive(Default)]
pub struct Io {
    /// The final state (`--out`), written after the last step.
    pub out: Option<crate::format::SharedFile>,
    /// The trace, its format and the offset of its next step.
    pub trace: Option<(crate::format::SharedFile, crate::format::TraceFormat, u64)>,
    /// How long this rank took to write the final state.
    pub written: std::time::Duration,
    /// The buffers the writing reuses.
    pub scratch: super::output::Scratch,
}

/// What the next run of the engine on this process starts from and writes (`stage`), and,
/// after it, its files (`unstage`).
type Staged = (Option<(super::input::Holding, Io)>, Option<Io>);

thread_local! {
    /// See [`Staged`].
    static STAGE: RefCell<Staged> = const { RefCell::new((None, None)) };
}

/// Give the next run of the MPI engine on this process its share of the scene and its files
/// (the command line's way: `run::simulate_from` makes the engine).
pub fn stage(holding: super::input::Holding, io: Io) {
    STAGE.with(|s| s.borrow_mut().0 = Some((holding, io)));
}

pub(super) fn take_stage() -> Option<(super::input::Holding, Io)> {
    STAGE.with(|s| s.borrow_mut().0.take())
}

pub(super) fn stage_io(io: Io) {
    STAGE.with(|s| s.borrow_mut().1 = Some(io));
}

/// The files of the last run, to commit (or drop, which removes them).
pub fn unstage() -> Option<Io> {
    STAGE.with(|s| s.borrow_mut().1.take())
}

/// Initialise MPI for this process (once; later calls do nothing) for a team of `threads`
/// per rank, with latency histograms if `timed`. Returns (rank, ranks).
pub fn init(timed: bool, threads: usize) -> Result<(usize, usize)> {
    JOB.with(|job| {
        let mut job = job.borrow_mut();
        if job.is_none() {
            quiet_waits_if_crowded(threads);
            shared_memory_if_one_node();
            let (universe, _level) = mpi::initialize_with_threading(mpi::Threading::Funneled)
                .ok_or_else(|| Error::Usage("MPI could not be initialised".into()))?;
            let comm = Comm::new(universe.world(), timed);
            *job = Some((universe, comm));
        }
        let (_, c) = job.as_ref().expect("initialised above");
        Ok((c.rank, c.size))
    })
}

/// CPUs online on this machine (all of them, whatever this process's CPU set).
pub fn online_cpus() -> usize {
    let count = |list: &str| -> Option<usize> {
        let mut n = 0;
        for part in list.trim().split(',') {
            let (a, b) = part.split_once('-').unwrap_or((part, part));
            n += b.trim().parse::<usize>().ok()? + 1 - a.trim().parse::<usize>().ok()?;
        }
        Some(n)
    };
    std::fs::read_to_string("/sys/devices/system/cpu/online")
        .ok()
        .and_then(|t| count(&t))
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |c| c.get()))
}

/// Whether the job's threads on this node outnumber its CPUs: `node_ranks` ranks of
/// `threads` workers each, or a team larger than its own CPU set.
pub fn crowded(node_ranks: usize, threads: usize) -> bool {
    node_ranks * threads > online_cpus() || team::oversubscribed(threads)
}

/// Open MPI busy-polls inside a blocking call. When the job's threads on this node outnumber
/// its CPUs (`mpirun` reports the ranks on the node in `OMPI_COMM_WORLD_LOCAL_SIZE` before MPI
/// starts), that spin takes the core that a thread being waited for needs: ask Open MPI to
/// yield instead, unless the user chose.
pub(super) fn quiet_waits_if_crowded(threads: usize) {
    let local: usize = std::env::var("OMPI_COMM_WORLD_LOCAL_SIZE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    if crowded(local, threads) && std::env::var_os("OMPI_MCA_mpi_yield_when_idle").is_none() {
        // SAFETY: called once, before MPI starts and before this process spawns any thread.
        unsafe { std::env::set_var("OMPI_MCA_mpi_yield_when_idle", "1") };
    }
}

/// A job whose ranks all share this node (`mpirun` reports the ranks in the job and on the
/// node before MPI starts) talks through shared memory alone, which Open MPI's `ob1` layer
/// does with its `vader` transport; without a choice, Open MPI first tries UCX, which is for
/// networks: that try took 230 ms of each rank's `MPI_Init` on the AMD EPYC 2-vCPU guest, 25 ms
/// without it (2026-12-20), as much as a 100 000-disc scene's whole run at density 0.7. The
/// user's choice (`--mca pml ...`, `OMPI_MCA_pml`) stands.
fn shared_memory_if_one_node() {
    let count = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<usize>().ok());
    let one_node = matches!(
        (count("OMPI_COMM_WORLD_SIZE"), count("OMPI_COMM_WORLD_LOCAL_SIZE")),
        (Some(all), Some(here)) if all == here
    );
    if one_node && std::env::var_os("OMPI_MCA_pml").is_none() {
        // SAFETY: called once, before MPI starts and before this process spawns any thread.
        unsafe { std::env::set_var("OMPI_MCA_pml", "ob1") };
    }
}

/// Run `f` with this process's MPI job ([`init`] first).
pub fn with_comm<T>(f: impl FnOnce(&mut Comm) -> T) -> Result<T> {
    JOB.with(|job| {
        let mut job = job.borrow_mut();
        match job.as_mut() {
            Some((_, c)) => Ok(f(c)),
            None => Err(Error::Usage(
                "--engine mpi: MPI is not initialised in this process".into(),
            )),
        }
    })
}

/// The MPI library's version string (for the sweep's CSV).
pub fn library_version() -> String {
    mpi::environment::library_version()
        // "Open MPI v4.1.4  package: ..." : the name and version come before the first gap.
        .map(|v| v.split("  ").next().unwrap_or("").trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// Make every rank end with rank 0's verdict: rank 0 sends its error (exit code and message),
/// or none, and every other rank returns the same error. Call at the points where only rank 0
/// can have failed (reading the input, writing files).
pub fn agree(result: Result<()>) -> Result<()> {
    with_comm(|c| super::input::agreed(c, result))?
}
