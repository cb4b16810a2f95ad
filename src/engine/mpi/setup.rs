//! Starting the MPI job: initialising MPI once per process, the cores a rank may use, and the
//! scene and start state read on rank 0 and shared with every rank; and one verdict from a
//! result each rank reached alone.

use super::Comm;
use super::wire::{Pack, Unpack};
use crate::error::{Error, Result};
use crate::format::checkpoint::Resume;
use crate::scene::Scene;
use crate::team;
use std::cell::RefCell;

thread_local! {
    /// The MPI job of this process: initialised once, on the main thread, which is the thread
    /// that runs worker 0 of every team (MPI is initialised `Funneled`).
    pub(super) static JOB: RefCell<Option<(mpi::environment::Universe, Comm)>> = const { RefCell::new(None) };
}

/// Initialise MPI for this process (once; later calls do nothing) for a team of `threads`
/// per rank, with latency histograms if `timed`. Returns (rank, ranks).
pub fn init(timed: bool, threads: usize) -> Result<(usize, usize)> {
    JOB.with(|job| {
        let mut job = job.borrow_mut();
        if job.is_none() {
            quiet_waits_if_crowded(threads);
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
    with_comm(|c| {
        let mut buf = Vec::new();
        if c.rank == 0
            && let Err(e) = &result
        {
            buf.extend_from_slice(&e.exit_code().to_le_bytes());
            buf.extend_from_slice(e.to_string().as_bytes());
        }
        c.broadcast(&mut buf);
        if c.rank == 0 || buf.len() < 4 {
            return result;
        }
        let code = i32::from_le_bytes(buf[..4].try_into().expect("4 bytes"));
        Err(Error::Rank {
            code,
            msg: String::from_utf8_lossy(&buf[4..]).into_owned(),
        })
    })?
}

/// Rank 0's scene (and the checkpoint it resumes, if any) on every rank: rank 0 reads it with
/// `load`; a failure there is every rank's failure, with the same message and exit code.
pub fn share_scene(
    load: impl FnOnce() -> Result<(Scene, Option<Resume>)>,
) -> Result<(Scene, Option<Resume>)> {
    let rank = with_comm(|c| c.rank)?;
    let mut loaded = None;
    let read = if rank == 0 {
        load()
            .and_then(|(s, resume)| match resume {
                // Refused here, on rank 0 before the others learn the scene, so that every
                // rank fails alike.
                Some(r) if r.skin > 0.0 => Err(Error::Usage(
                    "--engine mpi: this checkpoint was written by a run with a Verlet skin, \
                     which the MPI engine does not keep; continue it with --engine pinned or \
                     rayon"
                        .into(),
                )),
                resume => Ok((s, resume)),
            })
            .map(|s| loaded = Some(s))
    } else {
        Ok(())
    };
    agree(read)?;
    with_comm(|c| {
        let mut buf = Vec::new();
        if let Some((s, resume)) = &loaded {
            let mut p = Pack::default();
            p.u64(s.n() as u64);
            p.f64(s.l);
            p.f64(s.r);
            p.u64(s.steps);
            for i in 0..s.n() {
                p.f64(s.x[i]);
                p.f64(s.y[i]);
                p.f64(s.vx[i]);
                p.f64(s.vy[i]);
            }
            if let Some(r) = resume {
                p.u64(r.step);
                p.f64(r.tolerance);
                p.u32(u32::from(r.precision == crate::real::Precision::F32));
                for &id in &r.order {
                    p.u32(id);
                }
            }
            buf = p.0;
        }
        c.broadcast(&mut buf);
        if let Some(s) = loaded {
            return s;
        }
        let mut u = Unpack::new(&buf);
        let n = u.u64() as usize;
        let (l, r, steps) = (u.f64(), u.f64(), u.u64());
        let mut s = Scene::new(l, r, steps);
        for _ in 0..n {
            let (x, y, vx, vy) = (u.f64(), u.f64(), u.f64(), u.f64());
            s.push(x, y, vx, vy);
        }
        let resume = (!u.done()).then(|| Resume {
            step: u.u64(),
            tolerance: u.f64(),
            precision: if u.u32() == 1 {
                crate::real::Precision::F32
            } else {
                crate::real::Precision::F64
            },
            order: (0..n).map(|_| u.u32()).collect(),
            // Rank 0 refused a checkpoint with a skin (see `MpiEngine::new`).
            skin: 0.0,
            home: Vec::new(),
        });
        (s, resume)
    })
}
