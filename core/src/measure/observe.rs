//! Physical observables of a run (`--observe FILE.csv`): the quantities physicists measure
//! on a hard-disc gas, the same for every engine, so that the time-stepped engines can be
//! compared with the exact one on one chart.
//!
//! Per step `t` (unit mass, velocities per step, `kT = sum(v^2) / 2N`):
//! - `Z_wall = P A / (N kT)` with `P` the normal momentum given to the walls since the start
//!   per unit time per unit length of wall (all four, `4 L`), `A = L^2`;
//! - `Z_virial = 1 + V / (2 N kT t)` with `V` the collisional virial since the start, the sum
//!   over pair collisions of `r_ij . dp_i`;
//! - `approach_speed`: mean normal approach speed of the step's colliding pairs;
//! - `kurtosis = <v^4> / <v^2>^2` over the discs (2 in a 2-D Maxwell-Boltzmann gas,
//!   2N/(N+1) at fixed energy); `msd`: mean square displacement since the start.
//!
//! Every sum has an order fixed by the scene and the options (the sorted order within a
//! supercell row, rows and tasks added exactly), so the file has the same bits at every
//! thread and rank count, split and team schedule, run after run.
//!
//! `kT` in the Z columns is the mean over the steps so far (the time-stepped engines need not
//! conserve energy exactly). The `_step` columns are the same pressures from one step's
//! collisions alone, for block averages. The impulses come from the engine
//! ([`crate::engine::Impulses`]); engines that do not measure them leave their columns empty.

use crate::engine::{Impulses, StepInfo};
use crate::physics::moments::{Kinetic, displacement2, speed2};
use crate::physics::scene::Scene;

/// One step's row.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Row {
    /// The step (the time in the model's units).
    pub t: u64,
    /// The step's impulses.
    pub imp: Impulses,
    /// `Z_wall` since the start.
    pub z_wall: f64,
    /// `Z_virial` since the start.
    pub z_virial: f64,
    /// `Z_wall` of this step's bounces alone.
    pub z_wall_step: f64,
    /// `Z_virial` of this step's collisions alone.
    pub z_virial_step: f64,
    /// Mean normal approach speed of this step's colliding pairs (NaN: none collided).
    pub approach_speed: f64,
    /// `<v^4> / <v^2>^2`.
    pub kurtosis: f64,
    /// Mean square displacement since the start.
    pub msd: f64,
    /// `sum(v^2) / 2N` after the step.
    pub kt: f64,
}

/// Collects the rows of a run.
#[derive(Clone, Debug)]
pub struct Recorder {
    x0: Vec<f64>,
    y0: Vec<f64>,
    l: f64,
    wall: f64,
    virial: f64,
    kt_sum: f64,
    /// The rows so far.
    pub rows: Vec<Row>,
}

impl Recorder {
    /// Start from the run's initial state.
    pub fn new(scene: &Scene) -> Self {
        Recorder {
            x0: scene.x.clone(),
            y0: scene.y.clone(),
            l: scene.l,
            wall: 0.0,
            virial: 0.0,
            kt_sum: 0.0,
            rows: Vec::new(),
        }
    }

    /// Record the state after a step: the kinetic sums from the engine where it gives them
    /// (`StepInfo::kinetic`), else from the scene, in id order.
    pub fn record(&mut self, scene: &Scene, info: &StepInfo) {
        let n = scene.n().max(1) as f64;
        let Kinetic { v2, v4, msd } = info.kinetic.unwrap_or_else(|| {
            let mut k = Kinetic::default();
            for i in 0..scene.n() {
                let s = speed2(scene.vx[i], scene.vy[i]);
                k.v2 += s;
                k.v4 += s * s;
                k.msd += displacement2(scene.x[i] - self.x0[i], scene.y[i] - self.y0[i]);
            }
            k
        });
        let kt = v2 / (2.0 * n);
        self.kt_sum += kt;
        let imp = info.impulses;
        self.wall += imp.wall_momentum;
        self.virial += imp.virial;
        let steps = self.rows.len() as f64 + 1.0;
        let kt_mean = self.kt_sum / steps;
        let l = self.l;
        let z_wall = |w: f64, t: f64, kt: f64| w * l / (4.0 * t * n * kt);
        let z_vir = |v: f64, t: f64, kt: f64| 1.0 + v / (2.0 * n * kt * t);
        let measured = |v: f64| if imp.measured { v } else { f64::NAN };
        self.rows.push(Row {
            t: info.step,
            imp,
            z_wall: measured(z_wall(self.wall, steps, kt_mean)),
            z_virial: measured(z_vir(self.virial, steps, kt_mean)),
            z_wall_step: measured(z_wall(imp.wall_momentum, 1.0, kt)),
            z_virial_step: measured(z_vir(imp.virial, 1.0, kt)),
            approach_speed: if imp.measured && imp.pair_hits > 0 {
                imp.approach / imp.pair_hits as f64
            } else {
                f64::NAN
            },
            kurtosis: (v4 / n) / (v2 / n).powi(2),
            msd: msd / n,
            kt,
        });
    }

    /// The rows as columns under the CSV's names, in its order: `t` and the two counts (whole
    /// numbers, exact as f64 to 2^53), then the observables; NaN where not measured. The
    /// CSV and the Python module's arrays both come from here.
    pub fn columns(&self) -> Vec<(&'static str, Vec<f64>)> {
        let counted = |r: &Row, v: u64| if r.imp.measured { v as f64 } else { f64::NAN };
        let of = |f: &dyn Fn(&Row) -> f64| self.rows.iter().map(f).collect::<Vec<f64>>();
        vec![
            ("t", of(&|r| r.t as f64)),
            ("collisions", of(&|r| counted(r, r.imp.pair_hits))),
            ("wall_hits", of(&|r| counted(r, r.imp.wall_hits))),
            ("Z_wall", of(&|r| r.z_wall)),
            ("Z_virial", of(&|r| r.z_virial)),
            ("approach_speed", of(&|r| r.approach_speed)),
            ("kurtosis", of(&|r| r.kurtosis)),
            ("msd", of(&|r| r.msd)),
            ("kT", of(&|r| r.kt)),
            ("Z_wall_step", of(&|r| r.z_wall_step)),
            ("Z_virial_step", of(&|r| r.z_virial_step)),
        ]
    }

    /// The CSV text of the rows (empty fields where not measured), every value written
    /// exactly (shortest round-trip digits).
    pub fn csv(&self) -> String {
        let cols = self.columns();
        let names: Vec<&str> = cols.iter().map(|c| c.0).collect();
        let mut s = names.join(",") + "\n";
        for k in 0..self.rows.len() {
            let fields: Vec<String> = cols
                .iter()
                .enumerate()
                .map(|(c, (_, v))| match v[k] {
                    v if !v.is_finite() => String::new(),
                    v if c < 3 => format!("{}", v as u64),
                    // The shortest digits that read back to the same bits: the file is
                    // the values, not a rounding of them.
                    v => format!("{v:e}"),
                })
                .collect();
            s += &fields.join(",");
            s.push('\n');
        }
        s
    }

    /// Block averages over the last half of the steps.
    pub fn summary(&self, n: usize) -> Option<Summary> {
        let half = &self.rows[self.rows.len() / 2..];
        if half.is_empty() {
            return None;
        }
        let blocks = half.len().min(10);
        let per = half.len() / blocks;
        let used = &half[half.len() - per * blocks..];
        let chunks: Vec<&[Row]> = used.chunks(per).collect();
        let stat = |f: &dyn Fn(&[Row]) -> f64| Estimate::of(chunks.iter().map(|c| f(c)));
        let mean = |c: &[Row], g: fn(&Row) -> f64| c.iter().map(g).sum::<f64>() / c.len() as f64;
        let measured = used[0].imp.measured;
        let kt = mean(used, |r| r.kt);
        Some(Summary {
            first: used[0].t,
            last: used[used.len() - 1].t,
            blocks,
            z_wall: measured.then(|| stat(&|c| mean(c, |r| r.z_wall_step))),
            z_virial: measured.then(|| stat(&|c| mean(c, |r| r.z_virial_step))),
            approach: measured.then(|| {
                stat(&|c| {
                    let hits: u64 = c.iter().map(|r| r.imp.pair_hits).sum();
                    c.iter().map(|r| r.imp.approach).sum::<f64>() / hits.max(1) as f64
                })
            }),
            kurtosis: stat(&|c| mean(c, |r| r.kurtosis)),
            kt,
            n,
        })
    }
}

/// A mean and its standard error from block means.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// Mean of the blocks.
    pub mean: f64,
    /// Standard error of the mean (0 with one block).
    pub err: f64,
}

impl Estimate {
    fn of(v: impl Iterator<Item = f64>) -> Self {
        let v: Vec<f64> = v.collect();
        let k = v.len() as f64;
        let mean = v.iter().sum::<f64>() / k;
        let var = if v.len() > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (k - 1.0)
        } else {
            0.0
        };
        Estimate {
            mean,
            err: (var / k).sqrt(),
        }
    }
}

/// Block averages of a run's observables over the last half of its steps.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// First and last step averaged over.
    pub first: u64,
    /// See `first`.
    pub last: u64,
    /// Blocks the steps were cut into.
    pub blocks: usize,
    /// `Z` from the walls (None: the engine does not measure impulses).
    pub z_wall: Option<Estimate>,
    /// `Z` from the collisional virial.
    pub z_virial: Option<Estimate>,
    /// Mean normal approach speed of colliding pairs.
    pub approach: Option<Estimate>,
    /// Kurtosis of the speeds.
    pub kurtosis: Estimate,
    /// Mean `kT` over the steps.
    pub kt: f64,
    /// Discs.
    pub n: usize,
}

impl Summary {
    /// One line for the run's summary.
    pub fn line(&self) -> String {
        let e = |v: Option<Estimate>| {
            v.map_or("not measured by this engine".into(), |e| {
                format!("{:.4} +- {:.4}", e.mean, e.err)
            })
        };
        let want = (std::f64::consts::PI * self.kt).sqrt();
        let ratio = self
            .approach
            .map_or(String::new(), |a| format!(", {:.4} of it", a.mean / want));
        format!(
            "observables (steps {}..{}, {} blocks): Z_wall {}, Z_virial {}; approach speed {} \
             (sqrt(pi kT) = {want:.4}{ratio}); kurtosis {:.4} +- {:.4} (2N/(N+1) = {:.4})\n",
            self.first,
            self.last,
            self.blocks,
            e(self.z_wall),
            e(self.z_virial),
            e(self.approach),
            self.kurtosis.mean,
            self.kurtosis.err,
            2.0 * self.n as f64 / (self.n as f64 + 1.0)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_follow_their_definitions() {
        // Two discs of radius 1 in a 10 box at rest but for one bounce and one collision.
        let mut s = Scene::new(10.0, 1.0, 2);
        s.push(2.0, 5.0, 1.0, 0.0);
        s.push(8.0, 5.0, -1.0, 0.0);
        let mut rec = Recorder::new(&s);
        s.x[0] += 1.0;
        s.x[1] -= 1.0;
        let info = StepInfo {
            step: 1,
            impulses: Impulses {
                measured: true,
                pair_hits: 1,
                wall_hits: 2,
                virial: 4.0,
                wall_momentum: 4.0,
                approach: 2.0,
            },
            ..StepInfo::default()
        };
        rec.record(&s, &info);
        let r = rec.rows[0];
        // kT = (1 + 1) / 4; Z_wall = 4 * 10 / (4 * 1 * 2 * 0.5) = 10; Z_virial = 1 + 4 / 2.
        assert_eq!(r.kt, 0.5);
        assert_eq!(r.z_wall, 10.0);
        assert_eq!(r.z_virial, 3.0);
        assert_eq!(r.approach_speed, 2.0);
        assert_eq!(r.kurtosis, 1.0);
        assert_eq!(r.msd, 1.0);
        let csv = rec.csv();
        assert!(
            csv.starts_with("t,collisions,wall_hits,Z_wall,Z_virial,approach_speed,kurtosis,msd")
        );
        assert!(csv.lines().nth(1).unwrap().starts_with("1,1,2,1e1,3e0,"));
        // Every value reads back to its bits.
        let third = std::f64::consts::PI / 3.0;
        let mut rows = rec.clone();
        rows.rows[0].kt = third;
        let field = rows
            .csv()
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .nth(8)
            .unwrap()
            .to_string();
        assert_eq!(field.parse::<f64>().unwrap().to_bits(), third.to_bits());
        // Unmeasured impulses leave their columns empty.
        rec.record(
            &s,
            &StepInfo {
                step: 2,
                ..StepInfo::default()
            },
        );
        assert!(rec.csv().lines().nth(2).unwrap().starts_with("2,,,,,,1e0"));
    }

    #[test]
    fn block_errors_are_the_spread_of_block_means() {
        let s = {
            let mut s = Scene::new(10.0, 1.0, 1);
            s.push(5.0, 5.0, 1.0, 0.0);
            s
        };
        let mut rec = Recorder::new(&s);
        for t in 1..=40u64 {
            let imp = Impulses {
                measured: true,
                pair_hits: 1,
                virial: if t % 2 == 0 { 2.0 } else { 0.0 },
                approach: 1.0,
                ..Impulses::default()
            };
            rec.record(
                &s,
                &StepInfo {
                    step: t,
                    impulses: imp,
                    ..StepInfo::default()
                },
            );
        }
        let sm = rec.summary(1).unwrap();
        assert_eq!((sm.first, sm.last, sm.blocks), (21, 40, 10));
        // kT = 0.5, so a step's Z_virial is 1 + V: 3 and 1 by turns, 2 in every block.
        let z = sm.z_virial.unwrap();
        assert!((z.mean - 2.0).abs() < 1e-12 && z.err < 1e-12, "{z:?}");
        assert_eq!(sm.approach.unwrap().mean, 1.0);
    }
}
