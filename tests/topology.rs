//! The topology model and the pin plans on fixture trees of Linux's own files
//! (`tests/fixtures/topology`, written by its `make.py` in the form real machines have them):
//! a hybrid i7-13700, a two-socket Xeon with sub-NUMA clustering, an EPYC in NPS4, a VM with no
//! topology files, a container under a CPU quota, a machine with offline CPUs and an ARM
//! big.LITTLE; `collide topology` on each; bad files refused with their name; and, where hwloc
//! is installed, this machine read as `lstopo` reads it.

mod common;
use collide::team::topology::Kind;
use collide::team::{Pinning, TeamPlan, Topology, check_list, plan_on};
use common::{collide, stderr, tmpdir};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/topology")
        .join(name)
}

fn read(name: &str) -> Topology {
    Topology::read(&fixture(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn order(t: &Topology, mode: &str, n: usize) -> Vec<usize> {
    plan_on(&mode.parse::<Pinning>().unwrap(), n, 0, t)
        .into_iter()
        .map(|c| c.expect("pinned"))
        .collect()
}

fn count<T: Ord>(mut v: Vec<T>) -> usize {
    v.sort();
    v.dedup();
    v.len()
}

#[test]
fn a_hybrid_i7_has_p_cores_with_two_threads_and_e_cores_in_clusters() {
    let t = read("i7-13700");
    assert_eq!(t.cpus.len(), 24);
    assert_eq!(t.usable_cores(), 16);
    for c in &t.cpus {
        let (kind, threads) = if c.cpu < 16 {
            (Kind::P, 2)
        } else {
            (Kind::E, 1)
        };
        assert_eq!(c.kind, Some(kind), "cpu {}", c.cpu);
        assert_eq!(c.threads.len(), threads, "cpu {}", c.cpu);
        assert_eq!(c.l3, Some(0));
        assert_eq!(c.node, Some(0));
    }
    // E-cores share an L2 four at a time: two clusters.
    let e_l2: Vec<usize> = t.cpus[16..].iter().map(|c| c.l2.unwrap()).collect();
    assert_eq!(count(e_l2), 2);
    assert_eq!(
        t.get(17).unwrap().cluster_cpus.as_deref(),
        Some(&[16, 17, 18, 19][..])
    );
    // x86 has no cpu_capacity: the maximum frequency ranks them (4.1 against 5.2 GHz).
    let e = t.get(20).unwrap().capacity.unwrap();
    assert!((e - 4.1 / 5.2).abs() < 1e-9, "{e}");
    assert_eq!(t.get(0).unwrap().capacity, Some(1.0));
    assert_eq!(
        t.model.as_deref(),
        Some("13th Gen Intel(R) Core(TM) i7-13700")
    );
    assert_eq!(t.governor.as_deref(), Some("powersave"));
    assert_eq!(t.quota, None);
    assert!(t.cgroup_known);
    assert_eq!(t.parallelism(), 24);
    assert!(t.shape().contains("16 cores (8 P, 8 E)"), "{}", t.shape());
}

#[test]
fn compact_fills_p_cores_thread_by_thread_then_the_e_clusters() {
    let t = read("i7-13700");
    assert_eq!(order(&t, "compact", 24), (0..24).collect::<Vec<_>>());
}

#[test]
fn spread_takes_every_core_once_with_e_cores_before_second_threads() {
    let t = read("i7-13700");
    let seq = order(&t, "spread", 24);
    // The P-cores' first threads, then the E-cores alternating clusters, then second threads.
    assert_eq!(&seq[..8], &[0, 2, 4, 6, 8, 10, 12, 14]);
    assert_eq!(&seq[8..16], &[16, 20, 17, 21, 18, 22, 19, 23]);
    assert_eq!(&seq[16..], &[1, 3, 5, 7, 9, 11, 13, 15]);
    // More workers than CPUs wrap round.
    assert_eq!(order(&t, "spread", 26)[24..], [0, 2]);
}

#[test]
fn a_two_socket_xeon_with_snc2_has_nodes_smaller_than_its_l3s() {
    let t = read("xeon-2s-snc2");
    assert_eq!(t.packages(), vec![0, 1]);
    assert_eq!(t.nodes.len(), 4);
    assert_eq!(t.l3s.len(), 2);
    assert!(t.nodes.iter().all(|n| n.cpus.len() == 16));
    assert!(t.l3s.iter().all(|l| l.len() == 32));
    assert_eq!(t.usable_cores(), 32);
    assert!(t.one_kind);
    assert!(t.cpus.iter().all(|c| c.kind.is_none()));
    // Cgroup v1: a CFS quota of -1 is no quota, and the v1 cpuset is read.
    assert_eq!(t.quota, None);
    assert_eq!(t.cpuset.as_ref().map(Vec::len), Some(64));
    // A node is closer than the rest of its L3, the L3 than the other socket.
    let (a, same_node, same_l3, other) = (
        t.get(0).unwrap(),
        t.get(7).unwrap(),
        t.get(8).unwrap(),
        t.get(16).unwrap(),
    );
    assert!(t.distance(a, same_node) < t.distance(a, same_l3));
    assert!(t.distance(a, same_l3) < t.distance(a, other));
    assert_eq!(t.distance(a, t.get(32).unwrap()), 2);
}

#[test]
fn spread_on_a_xeon_alternates_sockets_then_nodes() {
    let t = read("xeon-2s-snc2");
    let seq = order(&t, "spread", 8);
    let node = |c: usize| t.get(c).unwrap().node.unwrap();
    let nodes: Vec<usize> = seq.iter().map(|&c| node(c)).collect();
    assert_eq!(nodes, vec![0, 2, 1, 3, 0, 2, 1, 3]);
    // Compact stays in node 0 (its 16 CPUs) before it leaves it, and in socket 0 before socket 1.
    let seq = order(&t, "compact", 64);
    assert!(seq[..16].iter().all(|&c| node(c) == 0), "{seq:?}");
    assert!(seq[16..32].iter().all(|&c| node(c) == 1), "{seq:?}");
    assert!(
        seq[..32]
            .iter()
            .all(|&c| t.get(c).unwrap().package == Some(0))
    );
    // Every usable CPU once.
    assert_eq!(count(seq), 64);
}

#[test]
fn an_epyc_in_nps4_has_eight_l3s_two_to_a_node() {
    let t = read("epyc-7543-nps4");
    assert_eq!(t.l3s.len(), 8);
    assert_eq!(t.nodes.len(), 4);
    assert!(t.l3s.iter().all(|l| l.len() == 8));
    for n in &t.nodes {
        let l3: Vec<usize> = n
            .cpus
            .iter()
            .map(|&c| t.get(c).unwrap().l3.unwrap())
            .collect();
        assert_eq!(count(l3), 2, "node {}", n.id);
    }
    // No cluster files here: unknown, and said so.
    assert!(
        t.unknown.iter().any(|u| u.starts_with("cluster")),
        "{:?}",
        t.unknown
    );
    let l3 = |c: usize| t.get(c).unwrap().l3.unwrap();
    // Spread: one worker per node first, then the nodes' other L3s.
    let seq = order(&t, "spread", 8);
    assert_eq!(count(seq.iter().map(|&c| l3(c)).collect()), 8, "{seq:?}");
    let nodes: Vec<usize> = seq[..4]
        .iter()
        .map(|&c| t.get(c).unwrap().node.unwrap())
        .collect();
    assert_eq!(nodes, vec![0, 1, 2, 3]);
    // Compact fills one L3 (4 cores, 8 threads) before the next.
    let seq = order(&t, "compact", 16);
    assert!(seq[..8].iter().all(|&c| l3(c) == 0), "{seq:?}");
    assert!(seq[8..].iter().all(|&c| l3(c) == 1), "{seq:?}");
    assert_eq!(&seq[..4], &[0, 32, 1, 33]);
}

#[test]
fn a_vm_without_topology_files_knows_only_its_cpus() {
    let t = read("vm-no-topology");
    assert_eq!(t.cpus.len(), 4);
    assert_eq!(t.usable_cores(), 4);
    for c in &t.cpus {
        assert_eq!(
            (c.package, c.core, c.l3, c.node, c.kind, c.capacity),
            (None, None, None, None, None, None)
        );
    }
    for what in [
        "package",
        "core (",
        "L3",
        "NUMA node",
        "core kinds",
        "capacity",
        "cgroup",
    ] {
        assert!(
            t.unknown.iter().any(|u| u.starts_with(what)),
            "{what}: {:?}",
            t.unknown
        );
    }
    assert!(!t.cgroup_known);
    assert_eq!(order(&t, "compact", 4), vec![0, 1, 2, 3]);
    assert_eq!(order(&t, "spread", 5), vec![0, 1, 2, 3, 0]);
    let o = collide(&[
        "topology",
        "--sysroot",
        fixture("vm-no-topology").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("CPU quota: unknown"), "{out}");
    assert!(out.contains("unknown:\n"), "{out}");
}

#[test]
fn a_container_is_bounded_by_the_smallest_quota_on_its_way_to_the_root() {
    let t = read("container-quota");
    let q = t.quota.as_ref().expect("a quota");
    // Its own cpu.max is 1.5 CPUs; its parent's 1 CPU is smaller and wins.
    assert_eq!(q.cpus, 1.0);
    assert!(
        q.file.ends_with("kubepods-pod1.slice/cpu.max"),
        "{}",
        q.file
    );
    assert_eq!(t.cpuset, Some(vec![2, 3, 4, 5]));
    assert_eq!(t.usable_ids(), vec![2, 3, 4, 5]);
    assert_eq!(t.parallelism(), 1);
    // The plan stays inside the cpuset; --team adapt runs one worker a step.
    let plan = TeamPlan::new(&t, &Pinning::Spread, 4);
    assert_eq!(plan.cpus, vec![Some(2), Some(3), Some(4), Some(5)]);
    assert_eq!(plan.adapt_max_workers, 1);
    let err = check_list(&[0], &t).unwrap_err();
    assert!(
        err.contains("CPU 0 is outside the cgroup's cpuset (2-5)"),
        "{err}"
    );
    assert!(check_list(&[2, 5], &t).is_ok());
}

#[test]
fn offline_cpus_are_left_out_and_named() {
    let t = read("online-holes");
    assert_eq!(t.usable_ids(), vec![0, 1, 2, 3, 8, 9, 10, 11]);
    assert_eq!(t.offline, vec![4, 5, 6, 7]);
    assert_eq!(order(&t, "compact", 9), vec![0, 1, 2, 3, 8, 9, 10, 11, 0]);
    let err = check_list(&[0, 5], &t).unwrap_err();
    assert!(err.contains("CPU 5 is offline"), "{err}");
    let err = check_list(&[12], &t).unwrap_err();
    assert!(
        err.contains("CPU 12 is not a CPU of this machine (online: 0-3,8-11)"),
        "{err}"
    );
}

#[test]
fn an_arm_big_little_ranks_its_cores_by_capacity() {
    let t = read("arm-big-little");
    for c in &t.cpus {
        let (kind, cap) = if c.cpu < 4 {
            (Kind::E, 446.0 / 1024.0)
        } else {
            (Kind::P, 1.0)
        };
        assert_eq!(c.kind, Some(kind));
        assert!((c.capacity.unwrap() - cap).abs() < 1e-12);
    }
    // Core ids restart in each cluster: the cores are still eight.
    assert_eq!(t.usable_cores(), 8);
    assert_eq!(order(&t, "compact", 8), vec![4, 5, 6, 7, 0, 1, 2, 3]);
    assert_eq!(order(&t, "spread", 8), vec![4, 5, 6, 7, 0, 1, 2, 3]);
    assert!(t.unknown.iter().any(|u| u.starts_with("model name")));
}

#[test]
fn the_json_has_every_field_scripts_read() {
    let o = collide(&[
        "topology",
        "--sysroot",
        fixture("i7-13700").to_str().unwrap(),
        "--json",
        "--pin",
        "spread",
        "-t",
        "10",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let cpus = v["cpus"].as_array().unwrap();
    assert_eq!(cpus.len(), 24);
    for key in ["cpu", "package", "node", "l3", "core", "kind", "capacity"] {
        assert!(cpus[0].get(key).is_some(), "no {key}");
    }
    assert_eq!(cpus[0]["kind"], "P");
    assert_eq!(cpus[16]["kind"], "E");
    assert_eq!(cpus[2]["core"], 4);
    assert_eq!(cpus[0]["capacity"], 1.0);
    assert!(v["quota_cpus"].is_null());
    let plan: Vec<u64> = v["plan"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(plan, vec![0, 2, 4, 6, 8, 10, 12, 14, 16, 20]);
    assert_eq!(v["adapt_max_workers"], 10);
    assert!(v["unknown"].is_array());
    let o = collide(&[
        "topology",
        "--sysroot",
        fixture("container-quota").to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["quota_cpus"], 1.0);
    assert_eq!(v["adapt_max_workers"], 1);
    // The default team is the model's: one worker under a quota of one CPU.
    assert_eq!(v["plan"].as_array().unwrap().len(), 1);
}

#[test]
fn the_tree_nests_nodes_and_l3s_as_each_part_does() {
    let text = |name: &str| {
        let o = collide(&["topology", "--sysroot", fixture(name).to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let indent = |s: &str, line: &str| {
        let l = s
            .lines()
            .find(|l| l.trim_start().starts_with(line))
            .unwrap_or_else(|| panic!("no {line}: {s}"));
        l.len() - l.trim_start().len()
    };
    // SNC: the L3 holds two nodes. NPS4: a node holds two L3s.
    let xeon = text("xeon-2s-snc2");
    assert!(
        indent(&xeon, "L3 #0") < indent(&xeon, "NUMANode 0"),
        "{xeon}"
    );
    let epyc = text("epyc-7543-nps4");
    assert!(
        indent(&epyc, "NUMANode 0") < indent(&epyc, "L3 #0"),
        "{epyc}"
    );
    let i7 = text("i7-13700");
    assert!(
        i7.contains("L2 #8 (cluster of 4 cores, CPUs 16-19)"),
        "{i7}"
    );
    assert!(i7.contains("Core 32 [E] capacity 0.79: PU 16"), "{i7}");
    assert!(i7.contains("Core 0 [P]: PU 0 PU 1"), "{i7}");
}

/// A copy of a fixture with one file rewritten.
fn broken(name: &str, rel: &str, text: &str) -> PathBuf {
    let dir = tmpdir(&format!("topo-{name}-{}", rel.replace('/', "_")));
    let copy = |from: &Path, to: &Path| {
        fn walk(from: &Path, to: &Path) {
            std::fs::create_dir_all(to).unwrap();
            for e in std::fs::read_dir(from).unwrap() {
                let p = e.unwrap().path();
                let q = to.join(p.file_name().unwrap());
                if p.is_dir() {
                    walk(&p, &q);
                } else {
                    std::fs::copy(&p, &q).unwrap();
                }
            }
        }
        walk(from, to)
    };
    copy(&fixture(name), &dir);
    std::fs::write(dir.join(rel), text).unwrap();
    dir
}

#[test]
fn malformed_files_are_refused_with_their_name() {
    let cases = [
        (
            "online-holes",
            "sys/devices/system/cpu/online",
            "0-3,,5\n",
            "empty item",
        ),
        (
            "online-holes",
            "sys/devices/system/cpu/online",
            "7-2\n",
            "runs backwards",
        ),
        (
            "i7-13700",
            "sys/devices/system/node/node0/cpulist",
            "0-x\n",
            "not a CPU id",
        ),
        (
            "container-quota",
            "sys/fs/cgroup/kubepods.slice/kubepods-pod1.slice/cpu.max",
            "lots\n",
            "neither 'max PERIOD' nor two numbers",
        ),
        (
            "container-quota",
            "sys/fs/cgroup/kubepods.slice/kubepods-pod1.slice/cpu.max",
            "150000 0\n",
            "neither 'max PERIOD' nor two numbers",
        ),
        (
            "i7-13700",
            "sys/devices/system/cpu/cpu3/topology/core_id",
            "three\n",
            "not a number",
        ),
        (
            "i7-13700",
            "proc/self/status",
            "Cpus_allowed_list:\t0-3,,5\n",
            "Cpus_allowed_list",
        ),
    ];
    for (name, rel, text, why) in cases {
        let dir = broken(name, rel, text);
        let o = collide(&["topology", "--sysroot", dir.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{rel}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains(rel) && err.contains(why),
            "{rel} {text:?}: {err}"
        );
        assert!(o.stdout.is_empty());
        assert!(!err.contains("panicked"), "{err}");
        let _ = std::fs::remove_dir_all(dir);
    }
    // `max` alone is no quota, not an error.
    let dir = broken(
        "container-quota",
        "sys/fs/cgroup/kubepods.slice/kubepods-pod1.slice/cpu.max",
        "max\n",
    );
    let t = Topology::read(&dir).unwrap();
    assert_eq!(t.quota.as_ref().map(|q| q.cpus), Some(1.5));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_options_are_refused_before_any_output() {
    let i7 = fixture("i7-13700");
    let holes = fixture("online-holes");
    for (args, why) in [
        (
            vec!["topology", "--sysroot", "/no/such/folder"],
            "not a folder",
        ),
        (vec!["topology", "--sysroot", file!()], "not a folder"),
        (
            vec![
                "topology",
                "--sysroot",
                holes.to_str().unwrap(),
                "--pin",
                "0,6",
            ],
            "CPU 6 is offline",
        ),
        (
            vec!["topology", "--sysroot", i7.to_str().unwrap(), "--pin", "-1"],
            "not a CPU id",
        ),
        (
            vec![
                "topology",
                "--sysroot",
                i7.to_str().unwrap(),
                "--pin",
                "0,99999999999999999999",
            ],
            "past the largest",
        ),
        (
            vec!["topology", "--sysroot", i7.to_str().unwrap(), "-t", "0"],
            "between 1 and",
        ),
    ] {
        let o = collide(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(why), "{args:?}: {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{args:?}");
    }
}

#[test]
fn a_run_refuses_a_pin_list_naming_a_cpu_it_may_not_use() {
    let dir = tmpdir("pin-refused");
    let out = dir.join("final.txt");
    let online = Topology::live().cpus.len();
    let missing = online.to_string();
    let o = collide(&[
        "run",
        "--preset",
        "rush-10k-0.9",
        "-t",
        "2",
        "--pin",
        &format!("0,{missing}"),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!(
            "--pin: CPU {missing} is not a CPU of this machine"
        )),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_summary_and_stats_say_where_each_worker_sits() {
    let (out, v) = run_with_stats(
        "pin-places",
        &["--preset", "rush-10k-0.9", "-t", "2", "--show-pinning"],
    );
    assert!(out.contains("  worker 0: CPU "), "{out}");
    let places = v["summary"]["pinned_places"].as_array().unwrap();
    assert_eq!(
        places.len(),
        v["summary"]["pinned_to"].as_array().unwrap().len()
    );
    assert!(places[0].as_str().unwrap().contains("node"), "{places:?}");
}

/// Our reading of this machine against hwloc's (`lstopo --of xml`), where hwloc is installed:
/// the same processing units, cores, packages, L3s and NUMA nodes among the CPUs we may use.
#[test]
fn this_machine_reads_as_lstopo_reads_it() {
    let Ok(o) = std::process::Command::new("lstopo")
        .args(["--of", "xml", "-"])
        .output()
    else {
        eprintln!("lstopo is not installed (apt-get install hwloc): the comparison did not run");
        return;
    };
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let xml = String::from_utf8_lossy(&o.stdout);
    let objects = |ty: &str| xml.matches(&format!("type=\"{ty}\"")).count();
    let l3 = xml.split("type=\"L3Cache\"").count().saturating_sub(1);
    let t = Topology::live();
    let n = |f: &dyn Fn(&collide::team::topology::Cpu) -> Option<usize>| {
        count(t.usable().filter_map(f).collect())
    };
    assert_eq!(objects("PU"), t.usable().count(), "PUs");
    assert_eq!(objects("Core"), t.usable_cores(), "cores");
    assert_eq!(objects("Package"), n(&|c| c.package), "packages");
    assert_eq!(l3, n(&|c| c.l3), "L3s");
    assert_eq!(objects("NUMANode"), n(&|c| c.node).max(1), "NUMA nodes");
}

/// `collide run ARGS --stats-json` in a fresh folder: the run's standard output and its
/// statistics document.
fn run_with_stats(name: &str, args: &[&str]) -> (String, serde_json::Value) {
    let dir = tmpdir(name);
    let json = dir.join("stats.json");
    let mut all = vec!["run"];
    all.extend(args);
    all.extend(["--stats-json", json.to_str().unwrap()]);
    let o = collide(&all);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(dir);
    (String::from_utf8_lossy(&o.stdout).into_owned(), v)
}

/// `--handicap` slows one worker and the speed shares learn it: its compute-bound speed falls
/// towards its fraction, the other's stays the fastest; `--stats` says so, and bad values are
/// refused before any output.
#[test]
fn a_handicapped_worker_is_learned_and_bad_handicaps_are_refused() {
    let (out, v) = run_with_stats(
        "handicap",
        &[
            "--preset",
            "rush-10k-0.9",
            "-t",
            "2",
            "--team",
            "fixed",
            "--handicap",
            "1:0.2",
            "--stats",
        ],
    );
    assert!(out.contains("learned speed per worker"), "{out}");
    let speeds = v["summary"]["speeds"].as_array().unwrap();
    let compute = |w: usize| speeds[w]["compute"].as_f64().unwrap();
    // Worker 1 runs at a fifth of its speed: even if another test's run took half of worker
    // 0's core, worker 1 stays the slower by far.
    assert!(compute(1) < 0.6, "{speeds:?}");
    assert!(compute(0) > 1.5 * compute(1), "{speeds:?}");
    assert_eq!(v["summary"]["shares"], "speed");
    assert_eq!(v["summary"]["handicap"][0][0], 1);
    let dir = tmpdir("handicap-refused");
    let final_ = dir.join("final.txt");
    for (args, why) in [
        (
            vec!["-t", "2", "--handicap", "2:0.5"],
            "no worker 2 in a team of 2",
        ),
        (vec!["-t", "2", "--handicap", "1:0"], "F must be above 0"),
        (vec!["-t", "2", "--handicap", "1:1.5"], "F must be above 0"),
        (vec!["-t", "2", "--handicap", "1:-0.5"], "F must be above 0"),
        (vec!["-t", "2", "--handicap", "x"], "is not W:F"),
        (
            vec!["--engine", "rayon", "-t", "2", "--handicap", "1:0.5"],
            "--engine rayon",
        ),
        (
            vec!["--engine", "rayon", "--shares", "equal"],
            "--engine rayon",
        ),
    ] {
        let mut all = vec![
            "run",
            "--preset",
            "rush-10k-0.9",
            "--out",
            final_.to_str().unwrap(),
        ];
        all.extend(&args);
        let o = collide(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(why), "{args:?}: {}", stderr(&o));
        assert!(!final_.exists(), "{args:?}");
    }
    let _ = std::fs::remove_dir_all(dir);
}
