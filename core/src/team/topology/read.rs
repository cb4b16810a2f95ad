//! Reading a [`Topology`] from Linux's files under a root folder.

use super::{Cpu, Kind, Node, Quota, Topology, cpulist};
use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Longest file read: sysfs files are a page at most, `proc/cpuinfo` of a 512-CPU machine
/// under a megabyte. Anything longer is not what Linux writes.
const MAX_FILE: u64 = 4 << 20;

/// The files under one root, and what was missing among them.
struct Files<'a> {
    root: &'a Path,
    /// Per-CPU fields that were missing: the field's description, and the CPUs.
    missing: BTreeMap<&'static str, Vec<usize>>,
    /// Whole-machine facts that were missing.
    unknown: Vec<String>,
}

impl Files<'_> {
    fn path(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }

    /// The file's text; None where it is missing or may not be read (both mean "unknown").
    fn text(&self, rel: &str) -> Result<Option<String>> {
        let path = self.path(rel);
        let f = match std::fs::File::open(&path) {
            Ok(f) => f,
            Err(_) => return Ok(None),
        };
        let mut bytes = Vec::new();
        if f.take(MAX_FILE + 1).read_to_end(&mut bytes).is_err() {
            return Ok(None);
        }
        if bytes.len() as u64 > MAX_FILE {
            return Err(Error::parse(
                &path,
                0,
                format!(
                    "longer than {} MiB: not a file Linux writes",
                    MAX_FILE >> 20
                ),
            ));
        }
        String::from_utf8(bytes)
            .map(Some)
            .map_err(|_| Error::parse(&path, 0, "the file is not text (invalid UTF-8)"))
    }

    /// A CPU list file.
    fn list(&self, rel: &str) -> Result<Option<Vec<usize>>> {
        match self.text(rel)? {
            None => Ok(None),
            Some(t) => cpulist::parse(&t)
                .map(Some)
                .map_err(|m| Error::parse(&self.path(rel), 1, format!("not a CPU list: {m}"))),
        }
    }

    /// A number file; a negative value (an ARM's `physical_package_id` of -1) is unknown.
    fn num(&self, rel: &str) -> Result<Option<u64>> {
        match self.text(rel)? {
            None => Ok(None),
            Some(t) => match t.trim().parse::<i64>() {
                Ok(n) if n < 0 => Ok(None),
                Ok(n) => Ok(Some(n as u64)),
                Err(_) => Err(Error::parse(
                    &self.path(rel),
                    1,
                    format!("'{}' is not a number", t.trim()),
                )),
            },
        }
    }

    /// Whether `rel` is a folder.
    fn is_dir(&self, rel: &str) -> bool {
        self.path(rel).is_dir()
    }

    /// Note that `what` of `cpu` was missing.
    fn miss(&mut self, what: &'static str, cpu: usize) {
        self.missing.entry(what).or_default().push(cpu);
    }
}

const CPU: &str = "sys/devices/system/cpu";

/// A list of CPU ids.
type List = Vec<usize>;

/// A line of `proc/self/cgroup`: its controllers (none for v2) and its path.
type Cgroup = (Vec<String>, String);

/// The numbers N of the `prefixN` entries of a folder, sorted.
fn numbered(dir: &Path, prefix: &str) -> Vec<usize> {
    let mut ids: Vec<usize> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let digits = name.strip_prefix(prefix)?;
            (!digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
                .then(|| digits.parse().ok())
                .flatten()
        })
        .collect();
    ids.sort_unstable();
    ids
}

/// A topology of CPUs known only by id (each its own core), for where nothing can be read.
pub(super) fn bare(ids: Vec<usize>) -> Topology {
    Topology {
        root: PathBuf::from("/"),
        cpus: ids
            .into_iter()
            .map(|cpu| Cpu {
                cpu,
                usable: true,
                package: None,
                die: None,
                cluster: None,
                core: None,
                threads: vec![cpu],
                cluster_cpus: None,
                l2: None,
                l3: None,
                node: None,
                kind: None,
                capacity: None,
                max_khz: None,
            })
            .collect(),
        offline: Vec::new(),
        allowed: None,
        cpuset: None,
        quota: None,
        cgroup_known: false,
        model: None,
        kernel: None,
        governor: None,
        one_kind: false,
        l2s: Vec::new(),
        l3s: Vec::new(),
        nodes: Vec::new(),
        unknown: Vec::new(),
    }
}

/// Read everything under `root`.
pub(super) fn read(root: &Path) -> Result<Topology> {
    let mut f = Files {
        root,
        missing: BTreeMap::new(),
        unknown: Vec::new(),
    };
    let (online, offline) = online_cpus(&mut f)?;
    let mut t = bare(online);
    t.root = root.to_path_buf();
    t.offline = offline;
    let ids: Vec<usize> = t.cpus.iter().map(|c| c.cpu).collect();
    let keep_online = |v: Vec<usize>| -> Vec<usize> {
        v.into_iter()
            .filter(|c| ids.binary_search(c).is_ok())
            .collect()
    };
    let mut l2s: Vec<Vec<usize>> = Vec::new();
    let mut l3s: Vec<Vec<usize>> = Vec::new();
    let mut capacity = BTreeMap::new();
    for c in &mut t.cpus {
        let id = c.cpu;
        let topo = format!("{CPU}/cpu{id}/topology");
        c.package = f
            .num(&format!("{topo}/physical_package_id"))?
            .map(|x| x as usize);
        c.die = f.num(&format!("{topo}/die_id"))?.map(|x| x as usize);
        // x86 writes 65535 (no APIC id) where the firmware enumerates no clusters.
        c.cluster = f
            .num(&format!("{topo}/cluster_id"))?
            .filter(|&x| x != 0xffff)
            .map(|x| x as usize);
        c.core = f.num(&format!("{topo}/core_id"))?.map(|x| x as usize);
        let threads = match f.list(&format!("{topo}/core_cpus_list"))? {
            Some(l) => Some(l),
            None => f.list(&format!("{topo}/thread_siblings_list"))?,
        };
        match threads.map(&keep_online) {
            Some(l) if l.contains(&id) => c.threads = l,
            _ => f.miss("SMT siblings (topology/core_cpus_list)", id),
        }
        c.cluster_cpus = f
            .list(&format!("{topo}/cluster_cpus_list"))?
            .map(&keep_online)
            .filter(|l| l.contains(&id));
        for (v, what) in [
            (
                c.package.is_none(),
                "package (topology/physical_package_id)",
            ),
            (c.core.is_none(), "core (topology/core_id)"),
            (c.die.is_none(), "die (topology/die_id)"),
            (
                c.cluster_cpus.is_none(),
                "cluster (topology/cluster_cpus_list)",
            ),
        ] {
            if v {
                f.miss(what, id);
            }
        }
        let (l2, l3) = caches(&f, id)?;
        let index_of = |set: Option<Vec<usize>>, all: &mut Vec<Vec<usize>>| {
            set.map(&keep_online).filter(|s| s.contains(&id)).map(|s| {
                all.iter().position(|x| *x == s).unwrap_or_else(|| {
                    all.push(s);
                    all.len() - 1
                })
            })
        };
        c.l2 = index_of(l2, &mut l2s);
        c.l3 = index_of(l3, &mut l3s);
        if c.l2.is_none() {
            f.miss("L2 (cache/index*/shared_cpu_list)", id);
        }
        if c.l3.is_none() {
            f.miss("L3 (cache/index*/shared_cpu_list)", id);
        }
        if let Some(cap) = f.num(&format!("{CPU}/cpu{id}/cpu_capacity"))? {
            capacity.insert(id, cap);
        }
        c.max_khz = f.num(&format!("{CPU}/cpu{id}/cpufreq/cpuinfo_max_freq"))?;
    }
    t.l2s = l2s;
    t.l3s = l3s;
    nodes(&mut f, &mut t, &keep_online)?;
    kinds(&mut f, &mut t, &capacity)?;
    if let Some(first) = t.cpus.first().map(|c| c.cpu) {
        t.governor = f
            .text(&format!("{CPU}/cpu{first}/cpufreq/scaling_governor"))?
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty());
    }
    if t.governor.is_none() {
        f.unknown
            .push("frequency governor (cpuN/cpufreq/scaling_governor)".into());
    }
    t.allowed = allowed(&f)?;
    if t.allowed.is_none() {
        f.unknown
            .push("affinity mask (proc/self/status Cpus_allowed_list)".into());
    }
    cgroup(&mut f, &mut t)?;
    t.model = model_name(&f)?;
    if t.model.is_none() {
        f.unknown.push("model name (proc/cpuinfo)".into());
    }
    t.kernel = f
        .text("proc/sys/kernel/osrelease")?
        .map(|s| s.trim().to_string());
    if t.kernel.is_none() {
        f.unknown
            .push("kernel release (proc/sys/kernel/osrelease)".into());
    }
    t.mark_usable();
    let mut unknown: Vec<String> = f
        .missing
        .iter()
        .map(|(what, cpus)| format!("{what} of CPUs {}", cpulist::format(cpus)))
        .collect();
    unknown.append(&mut f.unknown);
    t.unknown = unknown;
    Ok(t)
}

/// The online CPUs and the offline ones present: `cpu/online` where it exists, else every
/// `cpuN` folder whose `online` is not 0; where neither exists, the affinity mask or
/// `proc/cpuinfo`'s processors.
fn online_cpus(f: &mut Files) -> Result<(Vec<usize>, Vec<usize>)> {
    let dirs = numbered(&f.path(CPU), "cpu");
    let off = |f: &Files, id: usize| -> Result<bool> {
        Ok(f.num(&format!("{CPU}/cpu{id}/online"))? == Some(0))
    };
    let listed = f.list(&format!("{CPU}/online"))?;
    let mut online = Vec::new();
    let mut offline = Vec::new();
    match listed {
        Some(list) => {
            for id in list {
                // A CPU the list names that its own folder says is offline: the folder is
                // the newer word (the list is read first).
                if off(f, id)? {
                    offline.push(id);
                } else {
                    online.push(id);
                }
            }
            // Folders the list leaves out are CPUs present but offline.
            offline.extend(dirs.iter().filter(|d| !online.contains(d)));
        }
        None if !dirs.is_empty() => {
            f.unknown
                .push("online CPUs (sys/devices/system/cpu/online)".into());
            for id in dirs {
                if off(f, id)? {
                    offline.push(id);
                } else {
                    online.push(id);
                }
            }
        }
        None => {
            f.unknown.push("CPUs (sys/devices/system/cpu)".into());
            online = match allowed(f)? {
                Some(a) => a,
                None => processors(f)?,
            };
        }
    }
    offline.sort_unstable();
    offline.dedup();
    if online.is_empty() {
        return Err(Error::Usage(format!(
            "no online CPU found under {} (neither sys/devices/system/cpu nor proc/self/status \
             nor proc/cpuinfo names one)",
            f.root.display()
        )));
    }
    Ok((online, offline))
}

/// The processors `proc/cpuinfo` lists.
fn processors(f: &Files) -> Result<Vec<usize>> {
    let Some(text) = f.text("proc/cpuinfo")? else {
        return Ok(Vec::new());
    };
    let mut ids: Vec<usize> = text
        .lines()
        .filter(|l| l.starts_with("processor"))
        .filter_map(|l| l.split(':').nth(1)?.trim().parse().ok())
        .collect();
    ids.sort_unstable();
    ids.dedup();
    Ok(ids)
}

/// The CPUs of the L2 and the L3 `cpu` uses (data or unified caches; instruction caches do
/// not count).
fn caches(f: &Files, cpu: usize) -> Result<(Option<List>, Option<List>)> {
    let (mut l2, mut l3) = (None, None);
    let dir = format!("{CPU}/cpu{cpu}/cache");
    for k in numbered(&f.path(&dir), "index") {
        let idx = format!("{dir}/index{k}");
        let kind = f.text(&format!("{idx}/type"))?.unwrap_or_default();
        if kind.trim() == "Instruction" {
            continue;
        }
        let level = f.num(&format!("{idx}/level"))?;
        let shared = f.list(&format!("{idx}/shared_cpu_list"))?;
        match level {
            Some(2) => l2 = shared.or(l2),
            Some(3) => l3 = shared.or(l3),
            _ => {}
        }
    }
    Ok((l2, l3))
}

/// The NUMA nodes, and each online CPU's.
fn nodes(f: &mut Files, t: &mut Topology, online: &dyn Fn(Vec<usize>) -> Vec<usize>) -> Result<()> {
    let dir = "sys/devices/system/node";
    for id in numbered(&f.path(dir), "node") {
        if let Some(cpus) = f.list(&format!("{dir}/node{id}/cpulist"))? {
            t.nodes.push(Node {
                id,
                cpus: online(cpus),
            });
        }
    }
    for c in &mut t.cpus {
        c.node = t
            .nodes
            .iter()
            .find(|n| n.cpus.contains(&c.cpu))
            .map(|n| n.id);
        if c.node.is_none() {
            f.miss("NUMA node (sys/devices/system/node/nodeN/cpulist)", c.cpu);
        }
    }
    Ok(())
}

/// Core kinds and capacities: Intel's `cpu_core` / `cpu_atom` PMU folders name a hybrid
/// part's kinds; `cpu_capacity` (ARM, and newer x86 kernels) ranks cores where it differs;
/// the maximum frequency is the capacity of last resort.
fn kinds(f: &mut Files, t: &mut Topology, capacity: &BTreeMap<usize, u64>) -> Result<()> {
    let p = f.list("sys/devices/cpu_core/cpus")?;
    let e = f.list("sys/devices/cpu_atom/cpus")?;
    let all = |m: &dyn Fn(&Cpu) -> bool| t.cpus.iter().all(m);
    let by_capacity = all(&|c| capacity.contains_key(&c.cpu));
    let by_freq = all(&|c| c.max_khz.is_some_and(|k| k > 0));
    let top_cap = capacity.values().copied().max().unwrap_or(0);
    let top_khz = t.cpus.iter().filter_map(|c| c.max_khz).max().unwrap_or(0);
    let hybrid_files = p.is_some() || e.is_some();
    let capacity_differs = by_capacity && capacity.values().any(|&v| v != top_cap);
    for c in &mut t.cpus {
        c.capacity = if by_capacity && top_cap > 0 {
            Some(capacity[&c.cpu] as f64 / top_cap as f64)
        } else if by_freq {
            Some(c.max_khz.unwrap() as f64 / top_khz as f64)
        } else {
            None
        };
        c.kind = if hybrid_files {
            if p.as_ref().is_some_and(|l| l.contains(&c.cpu)) {
                Some(Kind::P)
            } else if e.as_ref().is_some_and(|l| l.contains(&c.cpu)) {
                Some(Kind::E)
            } else {
                None
            }
        } else if capacity_differs {
            Some(if capacity[&c.cpu] == top_cap {
                Kind::P
            } else {
                Kind::E
            })
        } else {
            None
        };
    }
    // One kind is known where the capacities agree, or where x86 has its one core PMU
    // (`devices/cpu`) and no hybrid pair.
    t.one_kind = !hybrid_files && !capacity_differs && (by_capacity || f.is_dir("sys/devices/cpu"));
    if !hybrid_files && !capacity_differs && !t.one_kind {
        f.unknown
            .push("core kinds (sys/devices/cpu_core, cpu_atom, cpuN/cpu_capacity)".into());
    }
    if hybrid_files {
        for c in t.cpus.iter().filter(|c| c.kind.is_none()) {
            f.missing
                .entry("kind (sys/devices/cpu_core/cpus, cpu_atom/cpus)")
                .or_default()
                .push(c.cpu);
        }
    }
    if t.cpus.iter().any(|c| c.capacity.is_none()) {
        f.unknown
            .push("capacity (cpuN/cpu_capacity, cpuN/cpufreq/cpuinfo_max_freq)".into());
    }
    Ok(())
}

/// `Cpus_allowed_list` of `proc/self/status`.
fn allowed(f: &Files) -> Result<Option<Vec<usize>>> {
    let rel = "proc/self/status";
    let Some(text) = f.text(rel)? else {
        return Ok(None);
    };
    for (i, line) in text.lines().enumerate() {
        if let Some(v) = line.strip_prefix("Cpus_allowed_list:") {
            return cpulist::parse(v)
                .map(Some)
                .map_err(|m| Error::parse(&f.path(rel), i + 1, format!("Cpus_allowed_list: {m}")));
        }
    }
    Ok(None)
}

/// The model name of `proc/cpuinfo` (x86's `model name`, else ARM's `Model` or `Hardware`).
fn model_name(f: &Files) -> Result<Option<String>> {
    let Some(text) = f.text("proc/cpuinfo")? else {
        return Ok(None);
    };
    for key in ["model name", "Model", "Hardware", "cpu model"] {
        let hit = text.lines().find_map(|l| {
            let (k, v) = l.split_once(':')?;
            (k.trim() == key && !v.trim().is_empty()).then(|| v.trim().to_string())
        });
        if hit.is_some() {
            return Ok(hit);
        }
    }
    Ok(None)
}

/// The cgroup paths of `proc/self/cgroup`: (controllers, path) per line; v2's line has no
/// controllers.
fn cgroups(f: &Files) -> Result<Option<Vec<Cgroup>>> {
    let rel = "proc/self/cgroup";
    let Some(text) = f.text(rel)? else {
        return Ok(None);
    };
    let mut out = Vec::new();
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let bad = |m: &str| Error::parse(&f.path(rel), i + 1, m.to_string());
        let mut parts = line.splitn(3, ':');
        let (Some(_id), Some(ctl), Some(path)) = (parts.next(), parts.next(), parts.next()) else {
            return Err(bad("not 'ID:CONTROLLERS:PATH'"));
        };
        if !path.starts_with('/') || path.split('/').any(|p| p == "..") {
            return Err(bad(&format!("the cgroup path '{path}' is not absolute")));
        }
        let ctl = ctl
            .split(',')
            .filter(|c| !c.is_empty())
            .map(str::to_string)
            .collect();
        out.push((ctl, path.trim_end_matches('/').to_string()));
    }
    Ok(Some(out))
}

/// `path` and each of its parents up to the root (`/a/b`, `/a`, ``).
fn up(path: &str) -> Vec<String> {
    let mut out = vec![path.to_string()];
    let mut p = path;
    while let Some(i) = p.rfind('/') {
        p = &p[..i];
        out.push(p.to_string());
    }
    out.dedup();
    out
}

/// The file `name` in the cgroup folder `base + path` or the nearest parent that has it (a
/// cpuset's effective CPUs are a parent's where the controller is not enabled below it).
fn nearest(f: &Files, base: &str, path: &str, name: &str) -> Option<String> {
    up(path)
        .into_iter()
        .map(|p| format!("{base}{p}/{name}"))
        .find(|rel| f.path(rel).is_file())
}

/// A cgroup v2 `cpu.max`: None for `max` (no quota), else the CPUs it allows.
fn cpu_max(f: &Files, rel: &str) -> Result<Option<Option<f64>>> {
    let Some(text) = f.text(rel)? else {
        return Ok(None);
    };
    let bad = || {
        Error::parse(
            &f.path(rel),
            1,
            format!(
                "'{}' is neither 'max PERIOD' nor two numbers 'QUOTA PERIOD' (microseconds)",
                text.trim()
            ),
        )
    };
    let words: Vec<&str> = text.split_whitespace().collect();
    let period = |w: Option<&&str>| -> Result<Option<u64>> {
        match w {
            None => Ok(None),
            Some(p) => match p.parse::<u64>() {
                Ok(p) if p > 0 => Ok(Some(p)),
                _ => Err(bad()),
            },
        }
    };
    match words.as_slice() {
        ["max"] | ["max", _] => {
            period(words.get(1))?;
            Ok(Some(None))
        }
        [q, _] => {
            let q: u64 = q.parse().map_err(|_| bad())?;
            let p = period(words.get(1))?.ok_or_else(bad)?;
            Ok(Some(Some(q as f64 / p as f64)))
        }
        _ => Err(bad()),
    }
}

/// A cgroup v1 quota in a folder: `cpu.cfs_quota_us` (-1: none) over `cpu.cfs_period_us`.
fn cfs_quota(f: &Files, dir: &str) -> Result<Option<Option<f64>>> {
    let qrel = format!("{dir}/cpu.cfs_quota_us");
    let Some(q) = f.text(&qrel)? else {
        return Ok(None);
    };
    let q: i64 = q
        .trim()
        .parse()
        .map_err(|_| Error::parse(&f.path(&qrel), 1, format!("'{}' is not a number", q.trim())))?;
    if q < 0 {
        return Ok(Some(None));
    }
    let prel = format!("{dir}/cpu.cfs_period_us");
    match f.num(&prel)? {
        Some(p) if p > 0 => Ok(Some(Some(q as f64 / p as f64))),
        _ => Err(Error::parse(
            &f.path(&prel),
            1,
            "a quota needs a positive period in microseconds",
        )),
    }
}

/// The quota and the effective cpuset, from the cgroups of `proc/self/cgroup` (v2 and v1).
fn cgroup(f: &mut Files, t: &mut Topology) -> Result<()> {
    let Some(groups) = cgroups(f)? else {
        f.unknown
            .push("cgroup (proc/self/cgroup): CPU quota and cpuset".into());
        return Ok(());
    };
    t.cgroup_known = true;
    let mut quota: Option<Quota> = None;
    let mut take = |cpus: f64, file: String| {
        if quota.as_ref().is_none_or(|q| cpus < q.cpus) {
            quota = Some(Quota { cpus, file });
        }
    };
    let mut cpuset: Option<Vec<usize>> = None;
    let mut narrow = |set: Vec<usize>| {
        cpuset = Some(match cpuset.take() {
            None => set,
            Some(old) => old.into_iter().filter(|c| set.contains(c)).collect(),
        });
    };
    for (ctl, path) in &groups {
        if ctl.is_empty() {
            // v2: one hierarchy, at sys/fs/cgroup (or its `unified` folder beside v1).
            for base in ["sys/fs/cgroup", "sys/fs/cgroup/unified"] {
                for p in up(path) {
                    let rel = format!("{base}{p}/cpu.max");
                    if let Some(Some(q)) = cpu_max(f, &rel)? {
                        take(q, rel);
                    }
                }
                if let Some(rel) = nearest(f, base, path, "cpuset.cpus.effective")
                    && let Some(set) = f.list(&rel)?
                {
                    narrow(set);
                }
            }
            continue;
        }
        let mount = ctl.join(",");
        if ctl.iter().any(|c| c == "cpu") {
            let bases = [format!("sys/fs/cgroup/{mount}"), "sys/fs/cgroup/cpu".into()];
            if let Some(base) = bases.iter().find(|b| f.is_dir(b)) {
                for p in up(path) {
                    if let Some(Some(q)) = cfs_quota(f, &format!("{base}{p}"))? {
                        take(q, format!("{base}{p}/cpu.cfs_quota_us"));
                    }
                }
            }
        }
        if ctl.iter().any(|c| c == "cpuset") {
            let bases = [
                format!("sys/fs/cgroup/{mount}"),
                "sys/fs/cgroup/cpuset".into(),
            ];
            let base = bases.iter().find(|b| f.is_dir(b));
            if let Some(rel) = base.and_then(|b| nearest(f, b, path, "cpuset.effective_cpus"))
                && let Some(set) = f.list(&rel)?
            {
                narrow(set);
            }
        }
    }
    t.quota = quota;
    t.cpuset = cpuset;
    if t.cpuset.is_none() {
        f.unknown
            .push("cpuset (cgroup cpuset.cpus.effective)".into());
    }
    Ok(())
}
