//! The machine in words (`collide topology`, as `lstopo` draws it) and as JSON for scripts,
//! with the team a pinning would get on it.

use super::{Cpu, Topology, cpulist};
use crate::team::Pinning;
use serde_json::{Value, json};

/// What a team of `threads` workers pinned by `pin` gets on a machine.
#[derive(Clone, Debug, PartialEq)]
pub struct TeamPlan {
    /// The pinning asked.
    pub pin: Pinning,
    /// Workers asked.
    pub threads: usize,
    /// Each worker's CPU (None: not pinned).
    pub cpus: Vec<Option<usize>>,
    /// The most workers a step of `--team adapt` runs.
    pub adapt_max_workers: usize,
}

impl TeamPlan {
    /// The plan of `threads` workers under `pin` on `topo`.
    pub fn new(topo: &Topology, pin: &Pinning, threads: usize) -> TeamPlan {
        let cpus = crate::team::pin::plan_on(pin, threads, 0, topo);
        let adapt_max_workers = if threads > 1 {
            crate::team::adapt_cap(&cpus, topo.parallelism()).unwrap_or(threads)
        } else {
            threads
        };
        TeamPlan {
            pin: pin.clone(),
            threads,
            cpus,
            adapt_max_workers,
        }
    }
}

impl Topology {
    /// Where a CPU sits, in a few words: `P-core, L3 #0, node 0` (the parts known).
    pub fn place(&self, cpu: usize) -> String {
        let Some(c) = self.get(cpu) else {
            return "not online".into();
        };
        let mut parts = Vec::new();
        match c.kind {
            Some(k) => parts.push(format!("{k}-core")),
            None if self.one_kind => {}
            None => parts.push("kind ?".into()),
        }
        parts.push(c.l3.map_or("L3 ?".into(), |i| format!("L3 #{i}")));
        parts.push(c.node.map_or("node ?".into(), |n| format!("node {n}")));
        parts.join(", ")
    }

    /// One line on the machine's shape: `1 package, 2 nodes, 8 L3s, 16 cores (8 P, 8 E), SMT
    /// on P-cores` (counts of the usable CPUs; "?" where unknown).
    pub fn shape(&self) -> String {
        let usable: Vec<&Cpu> = self.usable().collect();
        let count = |f: &dyn Fn(&Cpu) -> Option<usize>| -> String {
            if usable.iter().any(|c| f(c).is_none()) {
                return "?".into();
            }
            let mut v: Vec<usize> = usable.iter().filter_map(|c| f(c)).collect();
            v.sort_unstable();
            v.dedup();
            v.len().to_string()
        };
        let plural =
            |n: &str, one: &str, many: &str| format!("{n} {}", if n == "1" { one } else { many });
        let cores = self.usable_cores();
        let mut kinds = String::new();
        if usable.iter().any(|c| c.kind.is_some()) {
            let of = |k| {
                let mut v: Vec<usize> = usable
                    .iter()
                    .filter(|c| c.kind == Some(k))
                    .map(|c| Topology::core_key(c))
                    .collect();
                v.sort_unstable();
                v.dedup();
                v.len()
            };
            kinds = format!(" ({} P, {} E)", of(super::Kind::P), of(super::Kind::E));
        }
        let smt = if usable.len() > cores {
            "SMT on"
        } else {
            "no SMT"
        };
        format!(
            "{}, {}, {}, {}{kinds}, {} hardware threads, {smt}",
            plural(&count(&|c| c.package), "package", "packages"),
            plural(&count(&|c| c.node), "NUMA node", "NUMA nodes"),
            plural(&count(&|c| c.l3), "L3", "L3s"),
            plural(&cores.to_string(), "core", "cores"),
            usable.len()
        )
    }

    /// The quota in words: `1.50 CPUs (sys/fs/cgroup/job/cpu.max)`, `none`, or `unknown`.
    pub fn quota_words(&self) -> String {
        match (&self.quota, self.cgroup_known) {
            (Some(q), _) => format!("{:.2} CPUs ({})", q.cpus, q.file),
            (None, true) => "none".into(),
            (None, false) => "unknown".into(),
        }
    }

    /// The machine as `lstopo` draws it: packages, dies, nodes, L3s, shared L2s and cores, each
    /// inside the smallest that holds it, then the usable CPUs, the quota, and the team `plan`
    /// would get. `std_parallelism` is what the standard library counts (this machine only).
    pub fn describe(&self, plan: &TeamPlan, std_parallelism: Option<usize>) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "Machine: {}\n  {}\n  kernel {}, governor {}\n",
            self.model.as_deref().unwrap_or("model unknown"),
            self.shape(),
            self.kernel.as_deref().unwrap_or("unknown"),
            self.governor.as_deref().unwrap_or("unknown"),
        ));
        let tree = self.tree();
        for (depth, label) in &tree {
            s.push_str(&format!("{}{label}\n", "  ".repeat(depth + 1)));
        }
        let online: Vec<usize> = self.cpus.iter().map(|c| c.cpu).collect();
        let opt = |v: &Option<Vec<usize>>| v.as_deref().map_or("unknown".into(), cpulist::format);
        s.push_str(&format!(
            "online CPUs: {} (offline: {})\n",
            cpulist::format(&online),
            if self.offline.is_empty() {
                "none".into()
            } else {
                cpulist::format(&self.offline)
            }
        ));
        s.push_str(&format!(
            "usable CPUs: {} (affinity mask {}, cpuset {})\n",
            cpulist::format(&self.usable_ids()),
            opt(&self.allowed),
            opt(&self.cpuset)
        ));
        s.push_str(&format!("CPU quota: {}\n", self.quota_words()));
        let par = self.parallelism();
        s.push_str(&format!(
            "default team: {par} worker{} (usable CPUs{})\n",
            if par == 1 { "" } else { "s" },
            if self
                .quota
                .as_ref()
                .is_some_and(|q| (q.cpus.floor() as usize).max(1) < self.usable().count())
            {
                ", bounded by the quota"
            } else {
                ""
            }
        ));
        if let Some(p) = std_parallelism.filter(|&p| p != par) {
            s.push_str(&format!(
                "NOTE: std::thread::available_parallelism says {p}, the model {par}: the team's \
                 default follows the standard library\n"
            ));
        }
        s.push_str(&format!(
            "--pin {} -t {}: (worker: CPU, place)\n",
            plan.pin, plan.threads
        ));
        for (w, c) in plan.cpus.iter().enumerate() {
            match c {
                Some(c) => s.push_str(&format!("  worker {w}: CPU {c} ({})\n", self.place(*c))),
                None => s.push_str(&format!("  worker {w}: not pinned\n")),
            }
        }
        s.push_str(&format!(
            "--team adapt runs at most {} of them a step\n",
            plan.adapt_max_workers
        ));
        if !self.unknown.is_empty() {
            s.push_str("unknown:\n");
            for u in &self.unknown {
                s.push_str(&format!("  {u}\n"));
            }
        }
        s
    }

    /// The domains of the usable CPUs nested by containment, as (depth, label) in print order.
    fn tree(&self) -> Vec<(usize, String)> {
        let usable: Vec<&Cpu> = self.usable().collect();
        let ids = |f: &dyn Fn(&Cpu) -> bool| -> Vec<usize> {
            usable.iter().filter(|c| f(c)).map(|c| c.cpu).collect()
        };
        // (rank among kinds for equal sets, label, CPUs)
        let mut doms: Vec<(u8, String, Vec<usize>)> = Vec::new();
        for p in self.packages() {
            doms.push((0, format!("Package {p}"), ids(&|c| c.package == Some(p))));
            let mut dies: Vec<usize> = usable
                .iter()
                .filter(|c| c.package == Some(p))
                .filter_map(|c| c.die)
                .collect();
            dies.sort_unstable();
            dies.dedup();
            if dies.len() > 1 {
                for d in dies {
                    doms.push((
                        1,
                        format!("Die {d}"),
                        ids(&|c| c.package == Some(p) && c.die == Some(d)),
                    ));
                }
            }
        }
        for n in &self.nodes {
            doms.push((
                2,
                format!("NUMANode {}", n.id),
                ids(&|c| c.node == Some(n.id)),
            ));
        }
        for (i, _) in self.l3s.iter().enumerate() {
            doms.push((3, format!("L3 #{i}"), ids(&|c| c.l3 == Some(i))));
        }
        for (i, set) in self.l2s.iter().enumerate() {
            let cores: std::collections::BTreeSet<usize> = usable
                .iter()
                .filter(|c| c.l2 == Some(i))
                .map(|c| Topology::core_key(c))
                .collect();
            if cores.len() > 1 {
                doms.push((
                    4,
                    format!(
                        "L2 #{i} (cluster of {} cores, CPUs {})",
                        cores.len(),
                        cpulist::format(set)
                    ),
                    ids(&|c| c.l2 == Some(i)),
                ));
            }
        }
        let mut seen = std::collections::BTreeSet::new();
        for c in &usable {
            let key = Topology::core_key(c);
            if !seen.insert(key) {
                continue;
            }
            let threads = ids(&|d| Topology::core_key(d) == key);
            let mut label = match c.core {
                Some(k) => format!("Core {k}"),
                None => "Core ?".to_string(),
            };
            if let Some(k) = c.kind {
                label.push_str(&format!(" [{k}]"));
            }
            if let Some(cap) = c.capacity.filter(|&x| x < 1.0) {
                label.push_str(&format!(" capacity {cap:.2}"));
            }
            let pus: Vec<String> = threads.iter().map(|t| format!("PU {t}")).collect();
            label.push_str(&format!(": {}", pus.join(" ")));
            doms.push((5, label, threads));
        }
        doms.retain(|d| !d.2.is_empty());
        // Larger first, and of equal sets the wider kind first: each domain's parent is then
        // the last earlier one that holds it.
        doms.sort_by(|a, b| {
            b.2.len()
                .cmp(&a.2.len())
                .then(a.0.cmp(&b.0))
                .then(a.2.cmp(&b.2))
        });
        let mut depth = vec![0usize; doms.len()];
        let mut parent: Vec<Option<usize>> = vec![None; doms.len()];
        for i in 0..doms.len() {
            let holds = |j: usize| doms[i].2.iter().all(|c| doms[j].2.binary_search(c).is_ok());
            parent[i] = (0..i).rev().find(|&j| holds(j));
            depth[i] = parent[i].map_or(0, |p| depth[p] + 1);
        }
        // Print depth-first, children in order of their first CPU.
        let mut out = Vec::new();
        fn walk(
            i: Option<usize>,
            doms: &[(u8, String, Vec<usize>)],
            parent: &[Option<usize>],
            depth: &[usize],
            out: &mut Vec<(usize, String)>,
        ) {
            let mut kids: Vec<usize> = (0..doms.len()).filter(|&k| parent[k] == i).collect();
            kids.sort_by_key(|&k| (doms[k].2[0], doms[k].0));
            for k in kids {
                out.push((depth[k], doms[k].1.clone()));
                walk(Some(k), doms, parent, depth, out);
            }
        }
        walk(None, &doms, &parent, &depth, &mut out);
        out
    }

    /// The machine and a team plan as one JSON object: `cpus` (the usable CPUs, each with
    /// `cpu`, `package`, `die`, `node`, `l3`, `l2`, `core`, `threads`, `kind`, `capacity`),
    /// `online`, `offline`, `allowed`, `cpuset`, `quota_cpus`, `quota_file`, `parallelism`,
    /// `pin`, `threads`, `plan`, `places`, `adapt_max_workers`, `shape` and `unknown`.
    pub fn to_json(&self, plan: &TeamPlan) -> Value {
        let cpus: Vec<Value> = self
            .usable()
            .map(|c| {
                json!({
                    "cpu": c.cpu,
                    "package": c.package,
                    "die": c.die,
                    "node": c.node,
                    "l3": c.l3,
                    "l2": c.l2,
                    "core": c.core,
                    "threads": c.threads,
                    "kind": c.kind.map(|k| k.to_string()),
                    "capacity": c.capacity,
                    "max_mhz": c.max_khz.map(|k| k as f64 / 1000.0),
                })
            })
            .collect();
        let online: Vec<usize> = self.cpus.iter().map(|c| c.cpu).collect();
        json!({
            "model": self.model,
            "kernel": self.kernel,
            "governor": self.governor,
            "shape": self.shape(),
            "cpus": cpus,
            "online": online,
            "offline": self.offline,
            "allowed": self.allowed,
            "cpuset": self.cpuset,
            "quota_cpus": self.quota.as_ref().map(|q| q.cpus),
            "quota_file": self.quota.as_ref().map(|q| q.file.clone()),
            "parallelism": self.parallelism(),
            "pin": plan.pin.to_string(),
            "threads": plan.threads,
            "plan": plan.cpus,
            "places": plan.cpus.iter().map(|c| c.map(|c| self.place(c))).collect::<Vec<_>>(),
            "adapt_max_workers": plan.adapt_max_workers,
            "unknown": self.unknown,
        })
    }
}
