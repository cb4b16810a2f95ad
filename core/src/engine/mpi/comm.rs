//! The messages of the distributed engine, over MPI (rsmpi): every operation the driver needs,
//! on byte buffers, with what it sent and how long it waited counted for `--stats`.
//!
//! Only the thread that initialised MPI calls it (`Threading::Funneled`): worker 0 of each
//! rank's team, while the other workers wait at a barrier.

use mpi::Rank;
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::time::Instant;

/// Tags of the point-to-point messages, by direction, so that a rank's message to the rank
/// above never matches the one from the rank below.
const TAG_UP: i32 = 11;
const TAG_DOWN: i32 = 12;

/// What one rank sent and waited for, per kind of message.
#[derive(Default)]
pub struct CommStats {
    /// Messages sent (point-to-point, plus one per peer in an all-to-all or gather).
    pub messages: u64,
    /// Bytes sent.
    pub bytes: u64,
    /// Time per halo or velocity exchange with the neighbours, in ns.
    pub exchange_ns: Option<hdrhistogram::Histogram<u64>>,
    /// Time per global count (all-reduce), in ns.
    pub count_ns: Option<hdrhistogram::Histogram<u64>>,
    /// Time per migration (all-to-all) and per gather to rank 0, in ns.
    pub move_ns: Option<hdrhistogram::Histogram<u64>>,
}

fn hist() -> Option<hdrhistogram::Histogram<u64>> {
    hdrhistogram::Histogram::new_with_bounds(1, 3_600_000_000_000, 3).ok()
}

fn record(h: &mut Option<hdrhistogram::Histogram<u64>>, t0: Instant) {
    if let Some(h) = h {
        h.saturating_record((t0.elapsed().as_nanos() as u64).max(1));
    }
}

/// A message posted with [`Comm::post`] and not yet known to be delivered: its request and
/// the buffer it reads, which must outlive it.
struct Posted {
    req: mpi::request::Request<'static, [u8], mpi::request::StaticScope>,
    buf: *mut [u8],
}

/// A rank's view of the job.
pub struct Comm {
    world: SimpleCommunicator,
    /// This rank.
    pub rank: usize,
    /// Ranks in the job.
    pub size: usize,
    /// Ranks on this rank's node (sharing its memory).
    pub node_ranks: usize,
    /// This rank's place among them.
    pub node_rank: usize,
    /// Counters and timings (histograms only with `--stats`).
    pub stats: CommStats,
    posted: Vec<Posted>,
}

impl Comm {
    /// The world communicator; `timed`: keep latency histograms.
    pub fn new(world: SimpleCommunicator, timed: bool) -> Self {
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        let node = world.split_shared(rank as i32);
        let (node_ranks, node_rank) = (node.size() as usize, node.rank() as usize);
        let stats = if timed {
            CommStats {
                exchange_ns: hist(),
                count_ns: hist(),
                move_ns: hist(),
                ..CommStats::default()
            }
        } else {
            CommStats::default()
        };
        Comm {
            world,
            rank,
            size,
            node_ranks,
            node_rank,
            stats,
            posted: Vec::new(),
        }
    }

    /// Element-wise sum over all ranks, in place.
    pub fn sum(&mut self, v: &mut [u64]) {
        let t0 = Instant::now();
        let send = v.to_vec();
        self.world
            .all_reduce_into(&send[..], v, mpi::collective::SystemOperation::sum());
        self.count_sent(self.size.saturating_sub(1) as u64, 8 * v.len() as u64);
        record(&mut self.stats.count_ns, t0);
    }

    /// Element-wise maximum over all ranks, in place.
    pub fn max_u8(&mut self, v: &mut [u8]) {
        let t0 = Instant::now();
        let send = v.to_vec();
        self.world
            .all_reduce_into(&send[..], v, mpi::collective::SystemOperation::max());
        self.count_sent(self.size.saturating_sub(1) as u64, v.len() as u64);
        record(&mut self.stats.count_ns, t0);
    }

    /// Send `parts[q]` to every rank `q` and return what each rank sent here (the disc
    /// migration after the move).
    pub fn all_to_all(&mut self, parts: &[Vec<u8>]) -> Vec<Vec<u8>> {
        let t0 = Instant::now();
        let counts: Vec<i32> = parts.iter().map(|p| p.len() as i32).collect();
        let mut rcounts = vec![0i32; self.size];
        self.world.all_to_all_into(&counts[..], &mut rcounts[..]);
        let displs = offsets(&counts);
        let rdispls = offsets(&rcounts);
        let send = addressed(&parts.concat());
        let total: usize = rcounts.iter().map(|&c| c as usize).sum();
        let mut recv = vec![0u8; total + 1];
        {
            let sp = Partition::new(&send[..send.len() - 1], &counts[..], &displs[..]);
            let mut rp = PartitionMut::new(&mut recv[..total], &rcounts[..], &rdispls[..]);
            self.world.all_to_all_varcount_into(&sp, &mut rp);
        }
        let peers = parts
            .iter()
            .enumerate()
            .filter(|&(q, p)| q != self.rank && !p.is_empty())
            .count();
        self.count_sent(
            peers as u64,
            (send.len() - 1 - parts[self.rank].len()) as u64,
        );
        record(&mut self.stats.move_ns, t0);
        (0..self.size)
            .map(|q| {
                let at = rdispls[q] as usize;
                recv[at..at + rcounts[q] as usize].to_vec()
            })
            .collect()
    }

    /// Send `send[at[q]..at[q + 1]]` to every rank `q` (`at` has `size + 1` offsets) and receive
    /// what every rank sent here into `recv`, in rank order (its room reused: a trace routes
    /// every step), returning the offsets of each rank's part: the routing of the input and
    /// of the output, where a copy of a part would cost as much as the part.
    pub fn all_to_all_into(
        &mut self,
        send: &mut Vec<u8>,
        at: &[usize],
        recv: &mut Vec<u8>,
    ) -> Vec<usize> {
        let t0 = Instant::now();
        let counts: Vec<i32> = at.windows(2).map(|w| count_i32(w[1] - w[0])).collect();
        let mut rcounts = vec![0i32; self.size];
        self.world.all_to_all_into(&counts[..], &mut rcounts[..]);
        let displs: Vec<i32> = at[..self.size].iter().map(|&a| count_i32(a)).collect();
        let rdispls = offsets(&rcounts);
        let total: usize = rcounts.iter().map(|&c| c as usize).sum();
        // One spare byte each, so that neither buffer is empty (see `addressed`).
        let len = send.len();
        send.push(0);
        recv.clear();
        recv.resize(total + 1, 0);
        {
            let sp = Partition::new(&send[..len], &counts[..], &displs[..]);
            let mut rp = PartitionMut::new(&mut recv[..total], &rcounts[..], &rdispls[..]);
            self.world.all_to_all_varcount_into(&sp, &mut rp);
        }
        send.truncate(len);
        recv.truncate(total);
        let peers = counts
            .iter()
            .enumerate()
            .filter(|&(q, &c)| q != self.rank && c > 0)
            .count();
        self.count_sent(peers as u64, (len - counts[self.rank] as usize) as u64);
        record(&mut self.stats.move_ns, t0);
        let mut rat: Vec<usize> = rdispls.iter().map(|&d| d as usize).collect();
        rat.push(total);
        rat
    }

    /// Every rank's `mine`, on every rank, in rank order (small messages: verdicts, counts).
    pub fn all_gather(&mut self, mine: &[u8]) -> Vec<Vec<u8>> {
        let mut buf = Vec::new();
        if let Some(all) = self.gather(mine) {
            for part in &all {
                buf.extend_from_slice(&(part.len() as u64).to_le_bytes());
                buf.extend_from_slice(part);
            }
        }
        self.broadcast(&mut buf);
        let mut out = Vec::with_capacity(self.size);
        let mut at = 0;
        while at + 8 <= buf.len() {
            let n = u64::from_le_bytes(buf[at..at + 8].try_into().expect("8 bytes")) as usize;
            let end = (at + 8 + n).min(buf.len());
            out.push(buf[at + 8..end].to_vec());
            at = end;
        }
        out
    }

    /// Every rank's `v`, on every rank, in rank order.
    pub fn all_gather_u64(&mut self, v: &[u64]) -> Vec<Vec<u64>> {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.all_gather(&bytes)
            .iter()
            .map(|b| {
                b.chunks_exact(8)
                    .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
                    .collect()
            })
            .collect()
    }

    /// Wait until every rank has come here.
    pub fn barrier(&mut self) {
        let t0 = Instant::now();
        self.world.barrier();
        record(&mut self.stats.count_ns, t0);
    }

    /// Exchange with the neighbours: send `up` to rank `above` and `down` to rank `below`, and
    /// return what they sent here (from above, from below). Sends are posted before the
    /// receives, so the ring of exchanges cannot deadlock.
    pub fn neighbours(
        &mut self,
        above: Option<usize>,
        below: Option<usize>,
        up: &[u8],
        down: &[u8],
    ) -> (Vec<u8>, Vec<u8>) {
        let t0 = Instant::now();
        let world = &self.world;
        let (up_buf, down_buf) = (addressed(up), addressed(down));
        let (up, down) = (&up_buf[..up.len()], &down_buf[..down.len()]);
        let (from_above, from_below) = mpi::request::scope(|scope| {
            let s_up = above.map(|q| {
                world
                    .process_at_rank(q as Rank)
                    .immediate_send_with_tag(scope, up, TAG_UP)
            });
            let s_down = below.map(|q| {
                world
                    .process_at_rank(q as Rank)
                    .immediate_send_with_tag(scope, down, TAG_DOWN)
            });
            // What the rank above sends down, and the rank below sends up.
            let a = above.map_or_else(Vec::new, |q| {
                world
                    .process_at_rank(q as Rank)
                    .receive_vec_with_tag::<u8>(TAG_DOWN)
                    .0
            });
            let b = below.map_or_else(Vec::new, |q| {
                world
                    .process_at_rank(q as Rank)
                    .receive_vec_with_tag::<u8>(TAG_UP)
                    .0
            });
            if let Some(r) = s_up {
                r.wait();
            }
            if let Some(r) = s_down {
                r.wait();
            }
            (a, b)
        });
        let n = above.is_some() as u64 + below.is_some() as u64;
        let bytes = above.map_or(0, |_| up.len()) + below.map_or(0, |_| down.len());
        self.count_sent(n, bytes as u64);
        record(&mut self.stats.exchange_ns, t0);
        (from_above, from_below)
    }

    /// Start sending `up` to rank `above` and `down` to rank `below` without waiting for them
    /// to arrive; [`Comm::collect`] receives the neighbours' messages and completes these.
    /// The sends go out as soon as a rank's edge rows are done, so a neighbour that is behind
    /// costs nothing until its message is needed (the resolve pipeline of `engine::mpi`).
    pub fn post(&mut self, above: Option<usize>, below: Option<usize>, up: &[u8], down: &[u8]) {
        for (to, bytes, tag) in [(above, up, TAG_UP), (below, down, TAG_DOWN)] {
            let Some(q) = to else { continue };
            let len = bytes.len();
            // Owned until `collect` has waited for the send (see `addressed` for the extra byte).
            let buf: &'static mut [u8] = Box::leak(addressed(bytes).into_boxed_slice());
            let ptr: *mut [u8] = buf;
            let req = self
                .world
                .process_at_rank(q as Rank)
                .immediate_send_with_tag(mpi::request::StaticScope, &buf[..len], tag);
            self.posted.push(Posted { req, buf: ptr });
            self.count_sent(1, len as u64);
        }
    }

    /// Receive what the neighbours posted (from above, from below) and complete this rank's
    /// own posted sends.
    pub fn collect(&mut self, above: Option<usize>, below: Option<usize>) -> (Vec<u8>, Vec<u8>) {
        let t0 = Instant::now();
        let recv = |q: Option<usize>, tag| {
            q.map_or_else(Vec::new, |q| {
                self.world
                    .process_at_rank(q as Rank)
                    .receive_vec_with_tag::<u8>(tag)
                    .0
            })
        };
        let (a, b) = (recv(above, TAG_DOWN), recv(below, TAG_UP));
        for p in self.posted.drain(..) {
            p.req.wait();
            // SAFETY: the buffer came from `Box::leak` in `post`, and the send that read it is
            // complete, so nothing refers to it any more.
            drop(unsafe { Box::from_raw(p.buf) });
        }
        record(&mut self.stats.exchange_ns, t0);
        (a, b)
    }

    /// Gather every rank's bytes on rank 0 (None elsewhere).
    pub fn gather(&mut self, mine: &[u8]) -> Option<Vec<Vec<u8>>> {
        let t0 = Instant::now();
        let root = self.world.process_at_rank(0);
        let n = mine.len() as i32;
        let mine_buf = addressed(mine);
        let mine = &mine_buf[..mine.len()];
        let out = if self.rank == 0 {
            let mut counts = vec![0i32; self.size];
            root.gather_into_root(&n, &mut counts[..]);
            let displs = offsets(&counts);
            let total: usize = counts.iter().map(|&c| c as usize).sum();
            let mut all = vec![0u8; total + 1];
            {
                let mut rp = PartitionMut::new(&mut all[..total], &counts[..], &displs[..]);
                root.gather_varcount_into_root(mine, &mut rp);
            }
            Some(
                (0..self.size)
                    .map(|q| {
                        let at = displs[q] as usize;
                        all[at..at + counts[q] as usize].to_vec()
                    })
                    .collect(),
            )
        } else {
            root.gather_into(&n);
            root.gather_varcount_into(mine);
            self.count_sent(1, mine.len() as u64);
            None
        };
        record(&mut self.stats.move_ns, t0);
        out
    }

    /// Rank 0's `buf` on every rank.
    pub fn broadcast(&mut self, buf: &mut Vec<u8>) {
        let t0 = Instant::now();
        let root = self.world.process_at_rank(0);
        let mut n = buf.len() as u64;
        root.broadcast_into(&mut n);
        buf.resize(n as usize, 0);
        // An empty message is the length alone (see `addressed`).
        if n > 0 {
            root.broadcast_into(&mut buf[..]);
        }
        if self.rank == 0 {
            self.count_sent(self.size.saturating_sub(1) as u64, n);
        }
        record(&mut self.stats.count_ns, t0);
    }

    fn count_sent(&mut self, messages: u64, bytes: u64) {
        self.stats.messages += messages;
        self.stats.bytes += bytes;
    }
}

/// `bytes` in a buffer with a real address even when empty: an empty slice's dangling address
/// is 0x1, which Open MPI reads as `MPI_IN_PLACE`.
fn addressed(bytes: &[u8]) -> Vec<u8> {
    let mut v = Vec::with_capacity(bytes.len() + 1);
    v.extend_from_slice(bytes);
    v.push(0);
    v
}

/// A message length as MPI counts it; more than 2^31 - 1 bytes in one message is more than
/// MPI's `int` counts can say, so the run stops with that.
fn count_i32(n: usize) -> i32 {
    i32::try_from(n).unwrap_or_else(|_| {
        panic!("a message of {n} bytes: MPI counts at most 2^31 - 1 bytes in one message; run on more ranks")
    })
}

fn offsets(counts: &[i32]) -> Vec<i32> {
    counts
        .iter()
        .scan(0i32, |acc, &c| {
            let at = *acc;
            *acc += c;
            Some(at)
        })
        .collect()
}
