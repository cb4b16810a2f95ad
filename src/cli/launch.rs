//! A one-process engine started as one of several MPI ranks (`mpirun -n 64 collide run ...`
//! without `--engine mpi`) would run the whole scene on every rank: 64 copies of one run on
//! the same cores, all writing the same files. The launchers say so in the environment they
//! give each rank, so the process notices before it reads its input.
//!
//! The choice: rank 0 warns once and runs the scene alone; every other rank leaves at once
//! with exit 0, running and writing nothing. Refusing the launch (exit 2 on every rank) was
//! the other way, and is not taken because:
//! - the run the user asked for still happens, once, with its files and exit code; the
//!   warning says how to use the other ranks;
//! - the variables are a launcher's, not proof of a parallel job: a Slurm batch script run
//!   inside a many-task allocation may carry them too, and there a false alarm costs a
//!   warning, where a refusal would cost the run;
//! - the other ranks must exit 0: a launcher takes a rank's non-zero exit for a failed job and
//!   kills the rest, rank 0's run with them.

/// Where this process sits in a launch of several ranks, from its launcher's environment.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Launch {
    /// This process's rank.
    pub rank: usize,
    /// How many ranks the launcher started.
    pub ranks: usize,
    /// Which launcher's variables said so.
    pub launcher: &'static str,
}

/// The launchers' variables: (size, rank, launcher). Open MPI's mpirun, MPICH's and Intel
/// MPI's Hydra (PMI), MVAPICH, and a Slurm job step started by srun.
const VARIABLES: [(&str, &str, &str); 4] = [
    ("OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_RANK", "Open MPI"),
    ("PMI_SIZE", "PMI_RANK", "MPICH/PMI"),
    ("MV2_COMM_WORLD_SIZE", "MV2_COMM_WORLD_RANK", "MVAPICH"),
    ("SLURM_STEP_NUM_TASKS", "SLURM_PROCID", "Slurm"),
];

/// The launch described by `var` (an environment lookup), if it names more than one rank.
pub fn launch_from(var: impl Fn(&str) -> Option<String>) -> Option<Launch> {
    VARIABLES.iter().find_map(|&(size, rank, launcher)| {
        let ranks: usize = var(size)?.trim().parse().ok()?;
        let rank: usize = var(rank)?.trim().parse().ok()?;
        (ranks > 1 && rank < ranks).then_some(Launch {
            rank,
            ranks,
            launcher,
        })
    })
}

/// This process's launch, if it is one of several ranks.
pub fn launch() -> Option<Launch> {
    launch_from(|k| std::env::var(k).ok())
}

/// What a one-process run with `engine` does under `launch`: `true` if this rank is to run
/// the scene. Rank 0 warns on stderr (once: the other ranks say nothing).
pub fn runs_here(launch: Option<&Launch>, engine: &str) -> bool {
    let Some(l) = launch else {
        return true;
    };
    if l.rank == 0 {
        eprintln!("{}", warning(l, engine));
    }
    l.rank == 0
}

/// Rank 0's warning.
pub fn warning(l: &Launch, engine: &str) -> String {
    format!(
        "collide: warning: started as one of {} ranks ({}), but the {engine} engine runs in \
         one process: rank 0 runs the whole scene alone, and ranks 1-{} exit without running. \
         To share the scene among the ranks, use --engine mpi (a build with --features mpi)",
        l.ranks,
        l.launcher,
        l.ranks - 1
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn each_launcher_is_read() {
        for (size, rank, launcher) in VARIABLES {
            let got = launch_from(env(&[(size, "4"), (rank, "3")]));
            assert_eq!(
                got,
                Some(Launch {
                    rank: 3,
                    ranks: 4,
                    launcher
                })
            );
        }
    }

    #[test]
    fn one_rank_or_no_launcher_is_no_launch() {
        assert_eq!(launch_from(env(&[])), None);
        assert_eq!(
            launch_from(env(&[
                ("OMPI_COMM_WORLD_SIZE", "1"),
                ("OMPI_COMM_WORLD_RANK", "0")
            ])),
            None
        );
        // A size without a rank (a batch script's allocation, say) is not a launched rank.
        assert_eq!(launch_from(env(&[("SLURM_STEP_NUM_TASKS", "8")])), None);
        // Garbage is ignored, not trusted.
        assert_eq!(
            launch_from(env(&[("PMI_SIZE", "two"), ("PMI_RANK", "0")])),
            None
        );
        assert_eq!(
            launch_from(env(&[("PMI_SIZE", "2"), ("PMI_RANK", "5")])),
            None
        );
    }

    #[test]
    fn only_rank_zero_runs() {
        let l = |rank| Launch {
            rank,
            ranks: 3,
            launcher: "Open MPI",
        };
        assert!(runs_here(None, "pinned"));
        assert!(runs_here(Some(&l(0)), "pinned"));
        assert!(!runs_here(Some(&l(1)), "pinned"));
        assert!(!runs_here(Some(&l(2)), "exact"));
        let w = warning(&l(0), "exact");
        assert!(w.contains("3 ranks") && w.contains("exact") && w.contains("--engine mpi"));
    }
}
