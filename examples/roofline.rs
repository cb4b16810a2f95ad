//! The floors of the roofline table (`notes/experiments.md`, "Roofline"): what this
//! machine can do at best for the work a step does.
//!
//! * Memory bandwidth, the floor of the streaming phases (move, scatter, gather, write-back):
//!   a copy of a buffer far larger than the caches, on 1 thread and on every thread.
//! * The dependent latency of one collision, the floor of resolution along a chain: each pair
//!   shares a disc with the one before, so each waits for the last one's velocities.
//! * The throughput of independent collisions: pairs that share no disc, as many as the core
//!   can overlap.
//!
//! `cargo run --release --example roofline` prints one line per floor (medians of 7 runs).

use collide::physics::model::{PairGeom, resolve_pair};
use std::hint::black_box;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Copy bandwidth in GB/s (bytes read plus bytes written) with `threads` threads.
fn copy_gbs(threads: usize) -> f64 {
    const BYTES: usize = 256 << 20;
    let words = BYTES / 8 / threads;
    let mut src: Vec<Vec<u64>> = (0..threads).map(|t| vec![t as u64 + 1; words]).collect();
    let mut dst: Vec<Vec<u64>> = (0..threads).map(|_| vec![0u64; words]).collect();
    let runs: Vec<f64> = (0..7)
        .map(|_| {
            let t0 = Instant::now();
            std::thread::scope(|s| {
                for (d, sv) in dst.iter_mut().zip(src.iter_mut()) {
                    s.spawn(move || {
                        d.copy_from_slice(sv);
                        black_box(&d[words / 2]);
                    });
                }
            });
            (2 * BYTES) as f64 / t0.elapsed().as_secs_f64() / 1e9
        })
        .collect();
    median(runs)
}

/// Nanoseconds per collision along a chain of `n` discs in a row, each pair (k, k + 1)
/// colliding: disc k moves right into disc k + 1, which is at rest, so every pair in order
/// collides and hands the velocity on.
fn chain_ns(n: usize) -> f64 {
    let g = PairGeom::new(0.0, 0.0, 1.9, 0.0);
    let runs: Vec<f64> = (0..7)
        .map(|_| {
            let mut v = vec![(0.0f64, 0.0f64); n];
            v[0] = (1.0, 0.0);
            let t0 = Instant::now();
            let mut hits = 0u64;
            for k in 0..n - 1 {
                let (a, b) = v.split_at_mut(k + 1);
                let (p, q) = (&mut a[k], &mut b[0]);
                hits += resolve_pair(&g, (&mut p.0, &mut p.1), (&mut q.0, &mut q.1), 1e-7) as u64;
            }
            assert_eq!(hits as usize, n - 1, "every pair of the chain collides");
            black_box(&v);
            t0.elapsed().as_nanos() as f64 / (n - 1) as f64
        })
        .collect();
    median(runs)
}

/// Nanoseconds per collision of `n` independent pairs (2n discs, pair k is discs 2k and 2k+1).
fn independent_ns(n: usize) -> f64 {
    let g = PairGeom::new(0.0, 0.0, 1.9, 0.0);
    let runs: Vec<f64> = (0..7)
        .map(|_| {
            let mut v = vec![(0.0f64, 0.0f64); 2 * n];
            for k in 0..n {
                v[2 * k] = (1.0 + k as f64 * 1e-9, 0.0);
            }
            let t0 = Instant::now();
            let mut hits = 0u64;
            for pair in v.chunks_exact_mut(2) {
                let (a, b) = pair.split_at_mut(1);
                let (p, q) = (&mut a[0], &mut b[0]);
                hits += resolve_pair(&g, (&mut p.0, &mut p.1), (&mut q.0, &mut q.1), 1e-7) as u64;
            }
            assert_eq!(hits as usize, n);
            black_box(&v);
            t0.elapsed().as_nanos() as f64 / n as f64
        })
        .collect();
    median(runs)
}

fn main() {
    let threads = std::thread::available_parallelism().map_or(1, |c| c.get());
    let model = collide_lab::experiment::sweep::Machine::probe().cpu;
    println!("machine: {model}, {threads} CPUs; medians of 7 runs");
    println!(
        "copy bandwidth, 1 thread: {:.2} GB/s (read + write)",
        copy_gbs(1)
    );
    println!(
        "copy bandwidth, {threads} threads: {:.2} GB/s (read + write)",
        copy_gbs(threads)
    );
    // 64k discs (1 MB of velocities) stay in cache: the latency of the rule, not of memory.
    println!(
        "one collision in a dependent chain: {:.2} ns",
        chain_ns(1 << 16)
    );
    println!(
        "one collision among independent pairs: {:.2} ns",
        independent_ns(1 << 15)
    );
}
