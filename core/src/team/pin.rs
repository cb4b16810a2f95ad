//! Which core each worker is pinned to. Topology comes from
//! `/sys/devices/system/cpu/cpu*/topology`, so "compact" and "spread" mean the same on an i7 with
//! hyper-threads, a two-socket Xeon and a VM without them.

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
                let ids: Result<Vec<usize>, _> =
                    list.split(',').map(|t| t.trim().parse::<usize>()).collect();
                match ids {
                    Ok(v) if !v.is_empty() => Ok(Pinning::List(v)),
                    _ => Err(format!(
                        "'{s}' is not compact, spread, none or a list of CPU ids like 0,2,4"
                    )),
                }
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

/// One logical CPU we may run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct CpuInfo {
    /// Socket.
    pub package: usize,
    /// Physical core within the socket.
    pub core: usize,
    /// Logical CPU id (what affinity calls take).
    pub cpu: usize,
}

fn read_num(path: String) -> Option<usize> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

/// The logical CPUs this process may use, with their socket and core from sysfs (a CPU whose
/// topology cannot be read counts as a core of its own).
pub fn topology() -> Vec<CpuInfo> {
    let ids: Vec<usize> = core_affinity::get_core_ids()
        .map(|v| v.into_iter().map(|c| c.id).collect())
        .unwrap_or_default();
    ids.into_iter()
        .map(|cpu| {
            let base = format!("/sys/devices/system/cpu/cpu{cpu}/topology");
            CpuInfo {
                package: read_num(format!("{base}/physical_package_id")).unwrap_or(0),
                core: read_num(format!("{base}/core_id")).unwrap_or(cpu),
                cpu,
            }
        })
        .collect()
}

/// Order CPUs for a mode: compact walks cores keeping siblings together; spread takes the first
/// hardware thread of every core, then the second of every core, and so on.
pub fn order(mode: &Pinning, mut cpus: Vec<CpuInfo>) -> Vec<usize> {
    cpus.sort();
    match mode {
        Pinning::Compact => cpus.iter().map(|c| c.cpu).collect(),
        Pinning::Spread => {
            let mut rank = Vec::with_capacity(cpus.len());
            let mut k = 0;
            for (i, c) in cpus.iter().enumerate() {
                if i > 0 && (cpus[i - 1].package, cpus[i - 1].core) == (c.package, c.core) {
                    k += 1;
                } else {
                    k = 0;
                }
                rank.push((k, c.package, c.core, c.cpu));
            }
            rank.sort();
            rank.into_iter().map(|r| r.3).collect()
        }
        Pinning::None => Vec::new(),
        Pinning::List(v) => v.clone(),
    }
}

/// The core for each of `threads` workers (None: not pinned). More workers than CPUs wrap round.
pub fn plan(mode: &Pinning, threads: usize) -> Vec<Option<usize>> {
    plan_from(mode, threads, 0)
}

/// [`plan`] starting `skip` places into the order of cores: the team of the `k`-th of several
/// processes that share one CPU set (MPI ranks started unbound on one node) skips the cores
/// of the `k` teams before it instead of stacking on theirs.
pub fn plan_from(mode: &Pinning, threads: usize, skip: usize) -> Vec<Option<usize>> {
    let seq = order(mode, topology());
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

    fn i7() -> Vec<CpuInfo> {
        // 4 cores, 2 hardware threads each: Linux numbers siblings cpu k and k + 4.
        (0..8)
            .map(|cpu| CpuInfo {
                package: 0,
                core: cpu % 4,
                cpu,
            })
            .collect()
    }

    #[test]
    fn compact_keeps_siblings_together() {
        assert_eq!(order(&Pinning::Compact, i7()), vec![0, 4, 1, 5, 2, 6, 3, 7]);
    }

    #[test]
    fn spread_takes_one_thread_per_core_first() {
        assert_eq!(order(&Pinning::Spread, i7()), vec![0, 1, 2, 3, 4, 5, 6, 7]);
    }

    #[test]
    fn parses_lists() {
        assert_eq!(
            "0,2, 3".parse::<Pinning>().unwrap(),
            Pinning::List(vec![0, 2, 3])
        );
        assert!("fast".parse::<Pinning>().is_err());
    }
}
