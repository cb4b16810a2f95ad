//! The machine as the team sees it: packages, dies, NUMA nodes, L3 and L2 domains, physical
//! cores with their hardware threads, core kinds (an i7's P- and E-cores, an ARM's big and
//! LITTLE) and their relative capacity, which CPUs this process may use (online, affinity
//! mask, the cgroup's cpuset) and the CPU quota it runs under.
//!
//! Read from Linux's own files under a root folder (`/` for this machine, a fixture tree in
//! the tests, `collide topology --sysroot DIR`), as hwloc reads them: `sys/devices/system/cpu`,
//! `sys/devices/system/node`, `sys/devices/cpu_core` and `cpu_atom`, the cgroup files named by
//! `proc/self/cgroup`, `proc/self/status` and `proc/cpuinfo`. A file that is missing makes its
//! field unknown (listed in [`Topology::unknown`]), never a guess; a file that is there but
//! malformed is an error that names it. Domains are sets of CPUs, not levels of one tree,
//! because real parts nest them both ways: a sub-NUMA-clustered Xeon's node is smaller than
//! its L3, an NPS1 EPYC's node holds eight L3s. The pin plans (`pin.rs`) measure distance
//! between CPUs by the smallest domain they share.

pub mod cpulist;
mod describe;
mod read;

pub use describe::TeamPlan;

use crate::error::Result;
use std::path::{Path, PathBuf};

/// A kind of core on a hybrid part.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    /// Performance: Intel's `cpu_core`, or the highest `cpu_capacity`.
    P,
    /// Efficiency: Intel's `cpu_atom`, or any lower `cpu_capacity`.
    E,
}

impl std::fmt::Display for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Kind::P => "P",
            Kind::E => "E",
        })
    }
}

/// One online logical CPU.
#[derive(Clone, Debug, PartialEq)]
pub struct Cpu {
    /// Its id (what affinity calls take).
    pub cpu: usize,
    /// Whether this process may run on it (online, in the affinity mask and the cpuset).
    pub usable: bool,
    /// `topology/physical_package_id`: the socket.
    pub package: Option<usize>,
    /// `topology/die_id`.
    pub die: Option<usize>,
    /// `topology/cluster_id`: CPUs sharing an L2 on hybrid x86 parts, a cluster on ARM.
    pub cluster: Option<usize>,
    /// `topology/core_id`: the physical core, unique within a package.
    pub core: Option<usize>,
    /// The online hardware threads of its physical core, itself included (`core_cpus_list`;
    /// just itself where that is unknown).
    pub threads: Vec<usize>,
    /// The online CPUs of its cluster (`cluster_cpus_list`).
    pub cluster_cpus: Option<Vec<usize>>,
    /// Its L2: an index into [`Topology::l2s`].
    pub l2: Option<usize>,
    /// Its L3: an index into [`Topology::l3s`].
    pub l3: Option<usize>,
    /// Its NUMA node's number.
    pub node: Option<usize>,
    /// P or E on a hybrid part; None on a part of one kind, or where unknown.
    pub kind: Option<Kind>,
    /// Relative capacity, 1.0 for the fastest: `cpu_capacity`, else the maximum frequency.
    pub capacity: Option<f64>,
    /// `cpufreq/cpuinfo_max_freq`, in kHz.
    pub max_khz: Option<u64>,
}

/// A CPU quota: the cgroup's `cpu.max` (v2) or `cpu.cfs_quota_us` / `cpu.cfs_period_us`
/// (v1), the smallest on the way from the process's cgroup to the root.
#[derive(Clone, Debug, PartialEq)]
pub struct Quota {
    /// CPUs' worth of time per period (1.5: one and a half CPUs).
    pub cpus: f64,
    /// The file that set it, relative to the root read.
    pub file: String,
}

/// A NUMA node.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// Its number (`nodeN`).
    pub id: usize,
    /// Its online CPUs.
    pub cpus: Vec<usize>,
}

/// The machine, read from one root folder.
#[derive(Clone, Debug, PartialEq)]
pub struct Topology {
    /// The root read (`/` for this machine).
    pub root: PathBuf,
    /// Every online CPU, by id.
    pub cpus: Vec<Cpu>,
    /// CPUs present but offline.
    pub offline: Vec<usize>,
    /// `Cpus_allowed_list` (for this machine: the calling thread's affinity).
    pub allowed: Option<Vec<usize>>,
    /// The cgroup's effective cpuset.
    pub cpuset: Option<Vec<usize>>,
    /// The CPU quota, if any.
    pub quota: Option<Quota>,
    /// Whether the cgroup files were found at all (else "no quota" is unknown, not known).
    pub cgroup_known: bool,
    /// The CPU's model name (`proc/cpuinfo`).
    pub model: Option<String>,
    /// The kernel's release (`proc/sys/kernel/osrelease`).
    pub kernel: Option<String>,
    /// The frequency governor of the first online CPU.
    pub governor: Option<String>,
    /// Whether the machine's CPUs are all of one kind (known from the files).
    pub one_kind: bool,
    /// The distinct L2 domains (online CPUs of each), in order of their first CPU.
    pub l2s: Vec<Vec<usize>>,
    /// The distinct L3 domains, likewise.
    pub l3s: Vec<Vec<usize>>,
    /// The NUMA nodes, by number.
    pub nodes: Vec<Node>,
    /// What could not be read, one line each ("core_id of CPUs 0-3 (cpuN/topology/core_id)").
    pub unknown: Vec<String>,
}

impl Topology {
    /// Read the machine under `root`: `/` for this one, or a folder with Linux's layout
    /// beneath it (`root/sys/...`, `root/proc/...`).
    pub fn read(root: &Path) -> Result<Topology> {
        read::read(root)
    }

    /// This machine, with the calling thread's affinity as the mask: the files are read once
    /// a process (a machine does not change under a run), the affinity every call. Never
    /// fails: where sysfs cannot be read the CPUs the thread may use stand alone, each its
    /// own core, and the reason is in `unknown`.
    pub fn live() -> Topology {
        static READ: std::sync::OnceLock<Topology> = std::sync::OnceLock::new();
        let mut t = READ
            .get_or_init(|| {
                Topology::read(Path::new("/")).unwrap_or_else(|e| {
                    let mut t = read::bare(thread_affinity().unwrap_or_default());
                    t.unknown.push(format!("this machine's topology: {e}"));
                    t
                })
            })
            .clone();
        if let Some(mask) = thread_affinity() {
            t.allowed = Some(mask);
        }
        t.mark_usable();
        t
    }

    /// Recompute which CPUs are usable: online, in the mask and in the cpuset.
    fn mark_usable(&mut self) {
        for c in &mut self.cpus {
            c.usable = self.allowed.as_ref().is_none_or(|a| a.contains(&c.cpu))
                && self.cpuset.as_ref().is_none_or(|s| s.contains(&c.cpu));
        }
    }

    /// The CPU with id `cpu`, if online.
    pub fn get(&self, cpu: usize) -> Option<&Cpu> {
        self.cpus
            .binary_search_by_key(&cpu, |c| c.cpu)
            .ok()
            .map(|i| &self.cpus[i])
    }

    /// The CPUs this process may use, by id.
    pub fn usable(&self) -> impl Iterator<Item = &Cpu> {
        self.cpus.iter().filter(|c| c.usable)
    }

    /// The ids of the usable CPUs.
    pub fn usable_ids(&self) -> Vec<usize> {
        self.usable().map(|c| c.cpu).collect()
    }

    /// How many workers the machine runs at once: the usable CPUs, bounded by the quota
    /// (rounded down, at least 1), as `std::thread::available_parallelism` counts them.
    pub fn parallelism(&self) -> usize {
        let cpus = self.usable().count().max(1);
        match &self.quota {
            Some(q) => cpus.min((q.cpus.floor() as usize).max(1)),
            None => cpus,
        }
    }

    /// The position of CPU `cpu` in [`Topology::cpus`] (it must be online).
    pub(crate) fn index(&self, cpu: usize) -> usize {
        self.cpus
            .binary_search_by_key(&cpu, |c| c.cpu)
            .expect("an online CPU")
    }

    /// Each online CPU's domains, in the order of [`Topology::cpus`], smallest kinds first:
    /// its core, cluster, L2, L3, node, die and package, each as (an id unique among domains
    /// of its kind, its online CPUs), None where unknown.
    pub(crate) fn levels(&self) -> Vec<[Option<(usize, usize)>; 7]> {
        use std::collections::HashMap;
        let mut dies: HashMap<(usize, usize), usize> = HashMap::new();
        let mut packages: HashMap<usize, usize> = HashMap::new();
        for c in &self.cpus {
            if let Some(p) = c.package {
                *packages.entry(p).or_default() += 1;
                if let Some(d) = c.die {
                    *dies.entry((p, d)).or_default() += 1;
                }
            }
        }
        self.cpus
            .iter()
            .map(|c| {
                let die = c.package.zip(c.die);
                [
                    Some((Topology::core_key(c), c.threads.len())),
                    c.cluster_cpus.as_ref().map(|l| (l[0], l.len())),
                    c.l2.map(|i| (i, self.l2s[i].len())),
                    c.l3.map(|i| (i, self.l3s[i].len())),
                    c.node.and_then(|n| {
                        let x = self.nodes.iter().find(|x| x.id == n)?;
                        Some((n, x.cpus.len()))
                    }),
                    die.map(|(p, d)| ((p << 16) | d, dies[&(p, d)])),
                    c.package.map(|p| (p, packages[&p])),
                ]
            })
            .collect()
    }

    /// How far apart two CPUs are, from their [`Topology::levels`]: the size of the smallest
    /// domain both belong to, or `machine + 1` where they share none.
    pub(crate) fn apart(
        a: &[Option<(usize, usize)>; 7],
        b: &[Option<(usize, usize)>; 7],
        machine: usize,
    ) -> usize {
        a.iter()
            .zip(b)
            .filter_map(|(x, y)| match (x, y) {
                (Some((i, n)), Some((j, _))) if i == j => Some(*n),
                _ => None,
            })
            .min()
            .unwrap_or(machine + 1)
    }

    /// How far apart two online CPUs are: the number of online CPUs in the smallest domain
    /// both belong to (their core, L2 cluster, L3, node, die or package, whichever is
    /// smallest, as real parts nest L3s and nodes both ways), or one more than the machine's
    /// CPUs where they share none. Smaller is closer; 1 is the same CPU.
    pub fn distance(&self, a: &Cpu, b: &Cpu) -> usize {
        if a.cpu == b.cpu {
            return 1;
        }
        let levels = self.levels();
        Topology::apart(
            &levels[self.index(a.cpu)],
            &levels[self.index(b.cpu)],
            self.cpus.len(),
        )
    }

    /// The physical core `c` is a thread of, named by its first online thread.
    pub fn core_key(c: &Cpu) -> usize {
        c.threads.first().copied().unwrap_or(c.cpu).min(c.cpu)
    }

    /// How many physical cores have a usable thread.
    pub fn usable_cores(&self) -> usize {
        let mut keys: Vec<usize> = self.usable().map(Topology::core_key).collect();
        keys.sort_unstable();
        keys.dedup();
        keys.len()
    }

    /// The packages among the online CPUs (none where unknown).
    pub fn packages(&self) -> Vec<usize> {
        let mut p: Vec<usize> = self.cpus.iter().filter_map(|c| c.package).collect();
        p.sort_unstable();
        p.dedup();
        p
    }
}

/// The calling thread's CPU affinity, by id (None where it cannot be read).
pub(crate) fn thread_affinity() -> Option<Vec<usize>> {
    core_affinity::get_core_ids().map(|v| {
        let mut ids: Vec<usize> = v.into_iter().map(|c| c.id).collect();
        ids.sort_unstable();
        ids
    })
}
