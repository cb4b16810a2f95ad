//! Which CPU each worker is pinned to. The places come from the machine's topology
//! ([`super::topology`]): cores and their threads, L2 clusters, L3s, NUMA nodes, packages and
//! core kinds, so "compact" and "spread" mean the same on a hybrid i7, a two-socket Xeon with
//! sub-NUMA clusters, a chiplet EPYC and a VM that shows none of them.

use super::topology::{Cpu, Kind, Topology};
use std::str::FromStr;

/// How the team is placed on cores.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Pinning {
    /// Fill one physical core's hardware threads before moving to the next.
    Compact,
    /// One hardware thread per physical core first, then the second ones.
    Spread,
    /// Leave placement to the scheduler.
    None,
    /// These logical CPU ids, in worker order (wrapping round if there are more workers).
    List(Vec<usize>),
}

impl FromStr for Pinning {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "compact" => Ok(Pinning::Compact),
            "spread" => Ok(Pinning::Spread),
            "none" => Ok(Pinning::None),
            list => {
                let mut ids = Vec::new();
                for t in list.split(',').map(str::trim) {
                    match t.parse::<usize>() {
                        Ok(id) if id <= super::topology::cpulist::MAX_CPU_ID => ids.push(id),
                        _ if !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()) => {
                            return Err(format!(
                                "CPU {t} is past the largest CPU id Linux allows ({})",
                                super::topology::cpulist::MAX_CPU_ID
                            ));
                        }
                        _ => {
                            return Err(format!(
                                "'{s}' is not compact, spread, none or a list of CPU ids like \
                                 0,2,4 ('{t}' is not a CPU id: ids are whole numbers from 0)"
                            ));
                        }
                    }
                }
                Ok(Pinning::List(ids))
            }
        }
    }
}

impl std::fmt::Display for Pinning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Pinning::Compact => write!(f, "compact"),
            Pinning::Spread => write!(f, "spread"),
            Pinning::None => write!(f, "none"),
            Pinning::List(v) => {
                let s: Vec<String> = v.iter().map(|c| c.to_string()).collect();
                write!(f, "{}", s.join(","))
            }
        }
    }
}

/// A CPU's rank for "fastest kind first": P-cores (or one kind) before E-cores, then higher
/// capacity, then lower id.
fn speed_rank(c: &Cpu) -> (u8, std::cmp::Reverse<u64>, usize) {
    let kind = u8::from(c.kind == Some(Kind::E));
    let cap = (c.capacity.unwrap_or(1.0) * 1e6) as u64;
    (kind, std::cmp::Reverse(cap), c.cpu)
}

/// The usable CPUs in the order a mode places workers on them (empty for `none`; a list as
/// given).
///
/// - `compact`: start on the fastest kind of core, lowest id; each next worker takes the free
///   CPU closest to the previous one ([`Topology::distance`]: the same core, then the same L2
///   cluster, L3, node, die, package, whichever domain is smallest), ties to the same kind of
///   core, then the lowest id.
/// - `spread`: each next worker takes a free physical core as far as can be from those taken:
///   in the package with the fewest workers, then the node and the L3 with the fewest, P-cores
///   before E-cores, then the L2 cluster with the fewest, the higher capacity, the lowest id. Second hardware threads come only once
///   every core has one, in the same order of cores, so an E-core comes before a P-core's
///   second thread (as oneTBB and Intel advise for hybrid parts).
pub fn order(mode: &Pinning, topo: &Topology) -> Vec<usize> {
    let cpus: Vec<&Cpu> = topo.usable().collect();
    if cpus.is_empty() {
        return Vec::new();
    }
    let levels = topo.levels();
    let lv = |c: &Cpu| &levels[topo.index(c.cpu)];
    match mode {
        Pinning::Compact => {
            let mut free = cpus.clone();
            let first = (0..free.len())
                .min_by_key(|&i| speed_rank(free[i]))
                .expect("not empty");
            let mut prev = free.swap_remove(first);
            let mut seq = vec![prev.cpu];
            while !free.is_empty() {
                let i = (0..free.len())
                    .min_by_key(|&i| {
                        let c = free[i];
                        (
                            Topology::apart(lv(prev), lv(c), topo.cpus.len()),
                            c.kind != prev.kind,
                            c.cpu,
                        )
                    })
                    .expect("not empty");
                prev = free.swap_remove(i);
                seq.push(prev.cpu);
            }
            seq
        }
        Pinning::Spread => {
            // The usable threads of each physical core, named by its first usable one.
            let mut cores: Vec<Vec<&Cpu>> = Vec::new();
            for c in &cpus {
                let key = Topology::core_key(c);
                match cores.iter_mut().find(|k| Topology::core_key(k[0]) == key) {
                    Some(k) => k.push(c),
                    None => cores.push(vec![c]),
                }
            }
            // Workers so far in each domain: package, node, L3, L2 cluster (levels 6, 4, 3, 2
            // and 1 of `Topology::levels`).
            let mut count: std::collections::HashMap<(usize, usize), usize> = Default::default();
            let in_level =
                |count: &std::collections::HashMap<(usize, usize), usize>, c: &Cpu, l: usize| {
                    lv(c)[l].map_or(0, |(id, _)| count.get(&(l, id)).copied().unwrap_or(0))
                };
            let mut picked: Vec<Vec<&Cpu>> = Vec::new();
            while !cores.is_empty() {
                let i = (0..cores.len())
                    .min_by_key(|&i| {
                        let c = cores[i][0];
                        let l2 = if lv(c)[1].is_some() { 1 } else { 2 };
                        let (kind, cap, id) = speed_rank(c);
                        (
                            in_level(&count, c, 6),
                            in_level(&count, c, 4),
                            in_level(&count, c, 3),
                            kind,
                            in_level(&count, c, l2),
                            cap,
                            id,
                        )
                    })
                    .expect("not empty");
                let core = cores.swap_remove(i);
                for l in [1, 2, 3, 4, 6] {
                    if let Some((id, _)) = lv(core[0])[l] {
                        *count.entry((l, id)).or_default() += 1;
                    }
                }
                picked.push(core);
            }
            let most = picked.iter().map(Vec::len).max().unwrap_or(0);
            (0..most)
                .flat_map(|k| {
                    picked
                        .iter()
                        .filter_map(move |core| core.get(k).map(|c| c.cpu))
                })
                .collect()
        }
        Pinning::None => Vec::new(),
        Pinning::List(v) => v.clone(),
    }
}

/// Why a `--pin` list cannot be used on `topo`, naming the first CPU that is not there for
/// this process: past Linux's ids, not a CPU of the machine, offline, outside the affinity
/// mask, or outside the cgroup's cpuset.
pub fn check_list(ids: &[usize], topo: &Topology) -> Result<(), String> {
    use super::topology::cpulist::{MAX_CPU_ID, format};
    for &id in ids {
        let why = if id > MAX_CPU_ID {
            format!("is past the largest CPU id Linux allows ({MAX_CPU_ID})")
        } else if topo.offline.contains(&id) {
            "is offline".to_string()
        } else if topo.get(id).is_none() {
            let online: Vec<usize> = topo.cpus.iter().map(|c| c.cpu).collect();
            format!("is not a CPU of this machine (online: {})", format(&online))
        } else if let Some(a) = topo.allowed.as_ref().filter(|a| !a.contains(&id)) {
            format!("is outside this process's affinity mask ({})", format(a))
        } else if let Some(s) = topo.cpuset.as_ref().filter(|s| !s.contains(&id)) {
            format!("is outside the cgroup's cpuset ({})", format(s))
        } else {
            continue;
        };
        return Err(format!(
            "--pin: CPU {id} {why}; `collide topology` lists the CPUs this process may use"
        ));
    }
    Ok(())
}

/// The CPU for each of `threads` workers on this machine (None: not pinned). More workers
/// than usable CPUs wrap round.
pub fn plan(mode: &Pinning, threads: usize) -> Vec<Option<usize>> {
    plan_on(mode, threads, 0, &Topology::live())
}

/// [`plan`] starting `skip` places into the order of cores: the team of the `k`-th of several
/// processes that share one CPU set (MPI ranks started unbound on one node) skips the cores
/// of the `k` teams before it instead of stacking on theirs.
pub fn plan_from(mode: &Pinning, threads: usize, skip: usize) -> Vec<Option<usize>> {
    plan_on(mode, threads, skip, &Topology::live())
}

/// [`plan_from`] on a given machine.
pub fn plan_on(mode: &Pinning, threads: usize, skip: usize, topo: &Topology) -> Vec<Option<usize>> {
    let seq = order(mode, topo);
    (0..threads)
        .map(|w| (!seq.is_empty()).then(|| seq[(skip + w) % seq.len()]))
        .collect()
}

/// The calling thread's CPU affinity, put back when dropped. Worker 0 runs on the calling
/// thread and is pinned like the others; left pinned, everything the caller did after the
/// run ran on that one core: writing the final state spread its formatting over the CPUs the
/// thread may use, which had become one, and a sweep's next run, which reads the CPUs it may
/// use from the same mask, would have planned its whole team on that core.
pub(super) struct CallerAffinity {
    #[cfg(target_os = "linux")]
    set: Option<libc::cpu_set_t>,
}

/// The CPUs the first team's caller could use before it was pinned: where helper threads
/// started during a run (by the lead, pinned) go instead of inheriting the lead's one core.
#[cfg(target_os = "linux")]
static UNPINNED: std::sync::OnceLock<libc::cpu_set_t> = std::sync::OnceLock::new();

/// The calling thread's CPU set, or None where it does not fit a `cpu_set_t` (where the
/// caller was never pinned either: see `CPU_SET_SIZE`).
#[cfg(target_os = "linux")]
fn thread_cpus() -> Option<libc::cpu_set_t> {
    // SAFETY: `cpu_set_t` is plain bits, and all zeros is the empty set; the call writes at
    // most `size_of::<cpu_set_t>()` bytes into it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is a live, writable `cpu_set_t` of the size passed; pid 0 is this thread.
    let got =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    (got == 0).then_some(set)
}

/// Let the calling thread run on `set`; a refusal (a CPU taken away meanwhile) leaves it as
/// it is.
#[cfg(target_os = "linux")]
fn run_on(set: &libc::cpu_set_t) {
    // SAFETY: reads an initialised set of the size given.
    unsafe {
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set);
    }
}

impl CallerAffinity {
    pub(super) fn save() -> Self {
        #[cfg(target_os = "linux")]
        {
            let set = thread_cpus();
            if let Some(set) = set {
                UNPINNED.get_or_init(|| set);
            }
            CallerAffinity { set }
        }
        #[cfg(not(target_os = "linux"))]
        CallerAffinity {}
    }
}

impl Drop for CallerAffinity {
    fn drop(&mut self) {
        #[cfg(target_os = "linux")]
        if let Some(set) = &self.set {
            run_on(set);
        }
    }
}

/// How many CPUs a team's caller could use before it was pinned (what
/// `available_parallelism` says where no team ran yet, or off Linux).
pub fn usable_cpus() -> usize {
    #[cfg(target_os = "linux")]
    if let Some(set) = UNPINNED.get() {
        // SAFETY: counts the bits of a saved, initialised set.
        return (unsafe { libc::CPU_COUNT(set) } as usize).max(1);
    }
    std::thread::available_parallelism().map_or(1, |c| c.get())
}

/// Let the calling thread run on every CPU a team's caller could use before it was pinned
/// (nothing if no team ran yet, or off Linux). For helper threads started by a pinned worker,
/// which would otherwise share its one core: the trace's formatting threads, started by the
/// lead after each step.
pub fn unpin_current() {
    #[cfg(target_os = "linux")]
    if let Some(set) = UNPINNED.get() {
        run_on(set);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lists() {
        assert_eq!(
            "0,2, 3".parse::<Pinning>().unwrap(),
            Pinning::List(vec![0, 2, 3])
        );
        assert!("fast".parse::<Pinning>().is_err());
        assert!("-1".parse::<Pinning>().is_err());
        assert!("0,,1".parse::<Pinning>().is_err());
    }
}
