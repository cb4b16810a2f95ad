//! `collide topology`: the machine as the team sees it (`lstopo`'s tree with core kinds, the
//! usable CPUs, the quota) and the plan a `--pin` and `-t` would get, for this machine or a
//! copy of another's files.

use super::args::TopologyArgs;
use super::say;
use collide::error::{Error, Result};
use collide::options::MAX_THREADS;
use collide::team::{Pinning, TeamPlan, Topology, check_list};

/// Print the machine (or, with `--json`, one object) and the team plan asked.
pub(super) fn cmd_topology(a: &TopologyArgs) -> Result<()> {
    let (topo, std_par) = match &a.sysroot {
        Some(dir) => {
            if !dir.is_dir() {
                return Err(Error::Usage(format!(
                    "--sysroot {}: not a folder (give the folder that holds sys/ and proc/)",
                    dir.display()
                )));
            }
            (Topology::read(dir)?, None)
        }
        None => (
            Topology::live(),
            std::thread::available_parallelism().ok().map(|n| n.get()),
        ),
    };
    let threads = a
        .threads
        .unwrap_or_else(|| std_par.unwrap_or(topo.parallelism()));
    if threads == 0 || threads > MAX_THREADS {
        return Err(Error::Usage(format!(
            "--threads must be between 1 and {MAX_THREADS}, not {threads}"
        )));
    }
    if let Pinning::List(ids) = &a.pin {
        check_list(ids, &topo).map_err(Error::Usage)?;
    }
    let plan = TeamPlan::new(&topo, &a.pin, threads);
    if a.json {
        let mut v = topo.to_json(&plan);
        if let Some(p) = std_par {
            v["std_available_parallelism"] = p.into();
        }
        say(format!("{v:#}\n"))
    } else {
        say(topo.describe(&plan, std_par))
    }
}
