//! A one-process engine started as one of several MPI ranks (the launcher's variables, here set
//! by hand; `tests/mpi.rs` does it under a real `mpirun`): rank 0 warns and runs, the other
//! ranks exit 0 at once, running nothing and writing nothing.

mod common;
use common::*;
use std::process::Command;

fn as_rank(rank: usize, ranks: usize, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_collide"))
        .args(args)
        .env("OMPI_COMM_WORLD_SIZE", ranks.to_string())
        .env("OMPI_COMM_WORLD_RANK", rank.to_string())
        .output()
        .unwrap()
}

#[test]
fn only_rank_0_runs_and_warns() {
    let dir = tmpdir("launch");
    let input = data("small/random10.in");
    let i = input.to_str().unwrap();
    for rank in [1, 4] {
        let out = dir.join(format!("rank{rank}.out"));
        let o = as_rank(
            rank,
            5,
            &["run", i, "-t", "1", "--out", out.to_str().unwrap()],
        );
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert!(
            o.stdout.is_empty() && o.stderr.is_empty(),
            "rank {rank} says nothing"
        );
        assert!(!out.exists(), "rank {rank} writes nothing");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        let o = as_rank(rank, 5, &[i, "1"]);
        assert!(
            o.status.success() && o.stdout.is_empty(),
            "the course form too"
        );
    }
    let out = dir.join("rank0.out");
    let o = as_rank(0, 5, &["run", i, "-t", "1", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.matches("warning").count(), 1, "{err}");
    assert!(
        err.contains("one of 5 ranks (Open MPI)")
            && err.contains("pinned engine")
            && err.contains("ranks 1-4 exit without running")
            && err.contains("--engine mpi"),
        "{err}"
    );
    let alone = dir.join("alone.out");
    collide_ok(&["run", i, "-t", "1", "--out", alone.to_str().unwrap()]);
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&alone).unwrap());
}
