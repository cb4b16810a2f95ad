//! Per-message and per-byte cost of an MPI message on this machine, for the communication
//! model in `notes/mpi.md`: `mpirun -n 2 target/release/examples/mpi_pingpong` (a build with
//! `--features mpi`). Ranks 0 and 1 bounce messages of 8 B to 1 MiB; half the median round
//! trip is the one-way time, and a least-squares line through (bytes, time) gives the
//! latency alpha (its intercept) and the inverse bandwidth beta (its slope). It also times an
//! 8-byte all-reduce, the engine's per-pass global count.

use mpi::traits::*;
use std::time::Instant;

fn main() {
    let universe = mpi::initialize().expect("MPI initialises");
    let world = universe.world();
    let (rank, size) = (world.rank(), world.size());
    assert!(size >= 2, "run with mpirun -n 2");
    let peer = if rank == 0 { 1 } else { 0 };
    let mut rows = Vec::new();
    for shift in (3..=20).step_by(1) {
        let n = 1usize << shift;
        let buf = vec![7u8; n];
        let mut back = vec![0u8; n];
        let reps = (2000 >> (shift / 3)).max(20);
        let mut times = Vec::with_capacity(reps);
        for _ in 0..reps + 5 {
            world.barrier();
            let t0 = Instant::now();
            if rank == 0 {
                world.process_at_rank(peer).send(&buf[..]);
                world.process_at_rank(peer).receive_into(&mut back[..]);
            } else if rank == 1 {
                world.process_at_rank(peer).receive_into(&mut back[..]);
                world.process_at_rank(peer).send(&buf[..]);
            }
            times.push(t0.elapsed().as_secs_f64() / 2.0);
        }
        times.drain(..5);
        times.sort_by(f64::total_cmp);
        rows.push((n as f64, times[times.len() / 2]));
    }
    let mut reduce = Vec::new();
    for _ in 0..2000 {
        let (mine, mut sum) = (1u64, 0u64);
        let t0 = Instant::now();
        world.all_reduce_into(&mine, &mut sum, mpi::collective::SystemOperation::sum());
        reduce.push(t0.elapsed().as_secs_f64());
    }
    reduce.sort_by(f64::total_cmp);
    if rank == 0 {
        let k = rows.len() as f64;
        let (sx, sy) = rows
            .iter()
            .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
        let (mx, my) = (sx / k, sy / k);
        let sxx: f64 = rows.iter().map(|&(x, _)| (x - mx) * (x - mx)).sum();
        let sxy: f64 = rows.iter().map(|&(x, y)| (x - mx) * (y - my)).sum();
        let beta = sxy / sxx;
        // The intercept from the small messages alone: the large ones fix the slope.
        let alpha = rows[0].1;
        println!("bytes,one_way_us");
        for (n, t) in &rows {
            println!("{n},{:.3}", t * 1e6);
        }
        println!(
            "alpha {:.2} us per message, beta {:.3} ns per byte ({:.2} GB/s), all-reduce of 8 B on {size} ranks: p50 {:.2} us",
            alpha * 1e6,
            beta * 1e9,
            1.0 / beta / 1e9,
            reduce[reduce.len() / 2] * 1e6
        );
    }
}
