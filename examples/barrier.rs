//! What a barrier costs under each wait policy: `cargo run --release --example barrier`.
//!
//! Two pinned threads meet at the barrier many times. In each round one of them (alternating)
//! first works for `skew` microseconds, so the other waits that long: with no skew the figure
//! is the round trip of the cache lines, with skew it shows what giving up the core costs when
//! the wait ends (a futex wake-up, and on a virtual machine the host waking a halted vCPU).
//! The figure printed is the time per round beyond the skew itself. `notes/design.md`
//! ("Barrier") has the table this prints and what it decided.

use collide::team::Barrier;
use std::time::{Duration, Instant};

fn busy(us: u64) {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_micros(us) {
        std::hint::spin_loop();
    }
}

/// Microseconds per round beyond the skew, for two threads pinned to cores 0 and 1.
fn per_round(b: &Barrier, skew_us: u64, rounds: u32) -> f64 {
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for me in 0..2u32 {
            s.spawn(move || {
                core_affinity::set_for_current(core_affinity::CoreId { id: me as usize });
                for r in 0..rounds {
                    if r % 2 == me {
                        busy(skew_us);
                    }
                    b.wait();
                }
            });
        }
    });
    t0.elapsed().as_secs_f64() * 1e6 / rounds as f64 - skew_us as f64
}

fn main() {
    let policies: [(&str, Duration, u32); 4] = [
        ("sleep at once", Duration::ZERO, 0),
        ("backoff, 64 yields, sleep", Duration::ZERO, 64),
        ("spin 50 us, sleep", Duration::from_micros(50), 64),
        (
            "spin 500 us, sleep (default)",
            Duration::from_micros(500),
            64,
        ),
    ];
    let skews = [0u64, 2, 10, 50, 200];
    print!("| policy |");
    for s in skews {
        print!(" skew {s} us |");
    }
    println!("\n|---|{}", "---|".repeat(skews.len()));
    for (name, spin, yields) in policies {
        print!("| {name} |");
        for skew in skews {
            let rounds = if skew >= 50 { 2_000 } else { 20_000 };
            let b = Barrier::with_policy(2, spin, yields);
            // Median of three, to ride out the machine's noise.
            let mut v: Vec<f64> = (0..3).map(|_| per_round(&b, skew, rounds)).collect();
            v.sort_by(f64::total_cmp);
            print!(" {:.2} |", v[1]);
        }
        println!();
    }
    println!("\n(microseconds per round beyond the skew; two threads pinned to cores 0 and 1)");
}
