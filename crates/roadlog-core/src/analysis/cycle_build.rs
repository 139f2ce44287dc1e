//! Building a representative drive cycle from recorded micro-trips (the study's method).
//!
//! **Statistics** of a 1 Hz speed trace (the cycle is a 1 Hz trace, so the data set is
//! measured the same way): duration, distance (Σv·1 s), mean speed (whole duration),
//! running speed (moving time), max, the mode shares of [`super::cycle`] (idle < 1 km/h;
//! acceleration a > 0.1 m/s², deceleration a < −0.1, cruise |a| ≤ 0.1 above 20 km/h, creep
//! below) with a = the central difference of the 1 Hz speed, RPA = Σv·a⁺/x, PKE =
//! Σmax(0, v²ᵢ₊₁ − v²ᵢ)/x, stops per km, and the speed–acceleration frequency distribution
//! (SAFD: speed bins 0–20–40–60–80–100+ km/h × acceleration bins at ±0.2, ±0.6, ±1.4 m/s²,
//! as frroye/driving_cycle), as shares of time.
//!
//! **Classes.** A micro-trip's traffic condition is its mean-speed band (configurable; by
//! default congested < 10 km/h, urban < 20, arterial < 30, free-flow above). A micro-trip
//! ends in exactly one stop, so its stop density (1/distance) follows from the same numbers;
//! it is printed, not used twice.
//!
//! **Criterion.** `J = Σₖ wₖ·|xₖ − Xₖ|/Xₖ + w_safd·½Σ|pᵢⱼ − Pᵢⱼ| + w_dur·|D − D*|/D*` over
//! mean speed, running speed, idle, acceleration, deceleration, cruise and creep shares, RPA
//! and PKE (x the candidate cycle's, X the data set's), the SAFD's total-variation distance,
//! the duration against the target D*, and `w_class·½Σ|s_c − S_c|` over the classes' time
//! shares.
//!
//! **Search.** Each class gets the target time `D*·share` (its share of the recorded
//! time). A candidate draws each class's micro-trips at random without replacement until
//! the class's time is the closest it can get to its target, then shuffles their order;
//! `candidates` candidates are drawn and the best kept, then improved by random
//! replacements within a class (kept when J falls). Statistics of a candidate are sums over
//! its micro-trips, so a candidate costs a few additions; the chosen cycle's statistics are
//! then recomputed on the assembled trace. Everything is driven by one seeded ChaCha8 stream:
//! the same inputs and seed give the same cycle.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub const SAFD_SPEED_EDGES_KMH: [f64; 5] = [20.0, 40.0, 60.0, 80.0, 100.0];
pub const SAFD_ACCEL_EDGES_MPS2: [f64; 6] = [-1.4, -0.6, -0.2, 0.2, 0.6, 1.4];
const SAFD_CELLS: usize = (SAFD_SPEED_EDGES_KMH.len() + 1) * (SAFD_ACCEL_EDGES_MPS2.len() + 1);
const IDLE_KMH: f64 = super::cycle::IDLE_KMH;
const A_MODE: f64 = 0.1;
const CRUISE_KMH: f64 = 20.0;

fn bin(edges: &[f64], x: f64) -> usize {
    edges.iter().take_while(|&&e| x >= e).count()
}

/// Additive sums of a 1 Hz trace: the statistics of a concatenation are the sums' ratios.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sums {
    pub duration_s: f64,
    pub distance_m: f64,
    pub moving_s: f64,
    pub idle_s: f64,
    pub accel_s: f64,
    pub decel_s: f64,
    pub cruise_s: f64,
    pub creep_s: f64,
    pub va_pos: f64,
    pub pke: f64,
    pub max_mps: f64,
    pub stops: u32,
    pub safd: Vec<f64>,
}

impl Default for Sums {
    fn default() -> Self {
        Self {
            duration_s: 0.0,
            distance_m: 0.0,
            moving_s: 0.0,
            idle_s: 0.0,
            accel_s: 0.0,
            decel_s: 0.0,
            cruise_s: 0.0,
            creep_s: 0.0,
            va_pos: 0.0,
            pke: 0.0,
            max_mps: 0.0,
            stops: 0,
            safd: vec![0.0; SAFD_CELLS],
        }
    }
}

impl Sums {
    /// The sums of a 1 Hz speed trace (m/s).
    pub fn of(v: &[f64]) -> Self {
        let mut s = Sums::default();
        let n = v.len();
        for i in 0..n {
            let a = match (i.checked_sub(1), (i + 1 < n).then_some(i + 1)) {
                (Some(p), Some(q)) => (v[q] - v[p]) / 2.0,
                (None, Some(q)) => v[q] - v[i],
                (Some(p), None) => v[i] - v[p],
                (None, None) => 0.0,
            };
            let kmh = v[i] * 3.6;
            s.duration_s += 1.0;
            s.distance_m += v[i];
            s.max_mps = s.max_mps.max(v[i]);
            if kmh < IDLE_KMH {
                s.idle_s += 1.0;
                if i > 0 && v[i - 1] * 3.6 >= IDLE_KMH {
                    s.stops += 1;
                }
            } else {
                s.moving_s += 1.0;
                if a > A_MODE {
                    s.accel_s += 1.0;
                } else if a < -A_MODE {
                    s.decel_s += 1.0;
                } else if kmh > CRUISE_KMH {
                    s.cruise_s += 1.0;
                } else {
                    s.creep_s += 1.0;
                }
            }
            s.va_pos += v[i] * a.max(0.0);
            if i + 1 < n {
                s.pke += (v[i + 1] * v[i + 1] - v[i] * v[i]).max(0.0);
            }
            let cell = bin(&SAFD_SPEED_EDGES_KMH, kmh) * (SAFD_ACCEL_EDGES_MPS2.len() + 1)
                + bin(&SAFD_ACCEL_EDGES_MPS2, a);
            s.safd[cell] += 1.0;
        }
        s
    }

    pub fn add(&mut self, o: &Sums) {
        self.duration_s += o.duration_s;
        self.distance_m += o.distance_m;
        self.moving_s += o.moving_s;
        self.idle_s += o.idle_s;
        self.accel_s += o.accel_s;
        self.decel_s += o.decel_s;
        self.cruise_s += o.cruise_s;
        self.creep_s += o.creep_s;
        self.va_pos += o.va_pos;
        self.pke += o.pke;
        self.max_mps = self.max_mps.max(o.max_mps);
        self.stops += o.stops;
        for (a, b) in self.safd.iter_mut().zip(&o.safd) {
            *a += b;
        }
    }

    pub fn stats(&self) -> CycleStats {
        let d = self.duration_s.max(1e-9);
        let x = self.distance_m;
        CycleStats {
            duration_s: self.duration_s,
            distance_km: x / 1000.0,
            mean_speed_kmh: x / d * 3.6,
            running_speed_kmh: (self.moving_s > 0.0).then(|| x / self.moving_s * 3.6),
            max_speed_kmh: self.max_mps * 3.6,
            idle_share: self.idle_s / d,
            accel_share: self.accel_s / d,
            decel_share: self.decel_s / d,
            cruise_share: self.cruise_s / d,
            creep_share: self.creep_s / d,
            rpa_mps2: (x > 0.0).then(|| self.va_pos / x),
            pke_mps2: (x > 0.0).then(|| self.pke / x),
            stops_per_km: (x > 0.0).then(|| f64::from(self.stops) / (x / 1000.0)),
            safd: self.safd.iter().map(|c| c / d).collect(),
        }
    }
}

/// The statistics of a cycle or a data set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CycleStats {
    pub duration_s: f64,
    pub distance_km: f64,
    pub mean_speed_kmh: f64,
    pub running_speed_kmh: Option<f64>,
    pub max_speed_kmh: f64,
    pub idle_share: f64,
    pub accel_share: f64,
    pub decel_share: f64,
    pub cruise_share: f64,
    pub creep_share: f64,
    pub rpa_mps2: Option<f64>,
    pub pke_mps2: Option<f64>,
    pub stops_per_km: Option<f64>,
    /// Time shares, speed bin major: `safd[s * 7 + a]`.
    pub safd: Vec<f64>,
}

/// The SAFD's total-variation distance (0: equal, 1: disjoint).
pub fn safd_distance(a: &[f64], b: &[f64]) -> f64 {
    0.5 * a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>()
}

/// A traffic condition: micro-trips with a mean speed below `below_kmh` (and not in an
/// earlier class); `None` for the last, open class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrafficClass {
    pub name: String,
    #[serde(default)]
    pub below_kmh: Option<f64>,
}

/// Weights of the criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Weights {
    pub mean_speed: f64,
    pub running_speed: f64,
    pub idle_share: f64,
    pub accel_share: f64,
    pub decel_share: f64,
    pub cruise_share: f64,
    pub creep_share: f64,
    pub rpa: f64,
    pub pke: f64,
    pub safd: f64,
    pub duration: f64,
    /// On ½Σ|class share − the data set's| (the classes' time shares).
    pub class_shares: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self {
            mean_speed: 1.0,
            running_speed: 1.0,
            idle_share: 1.0,
            accel_share: 0.5,
            decel_share: 0.5,
            cruise_share: 0.5,
            creep_share: 0.5,
            rpa: 1.0,
            pke: 1.0,
            safd: 2.0,
            duration: 1.0,
            class_shares: 1.0,
        }
    }
}

/// `[cycle]` in the config: the classes, the criterion's weights and the search's size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CycleConfig {
    pub classes: Vec<TrafficClass>,
    pub weights: Weights,
    pub candidates: usize,
    pub improvements: usize,
    /// No step of the written schedule rises faster than this (m/s²).
    pub max_accel_mps2: f64,
    /// No step of the written schedule falls faster than this (m/s²).
    pub max_decel_mps2: f64,
}

impl Default for CycleConfig {
    fn default() -> Self {
        let c = |name: &str, below: Option<f64>| TrafficClass {
            name: name.into(),
            below_kmh: below,
        };
        Self {
            classes: vec![
                c("congested", Some(10.0)),
                c("urban", Some(20.0)),
                c("arterial", Some(30.0)),
                c("free-flow", None),
            ],
            weights: Weights::default(),
            candidates: 20_000,
            improvements: 20_000,
            max_accel_mps2: super::cycle_schedule::DEFAULT_LIMIT_MPS2,
            max_decel_mps2: super::cycle_schedule::DEFAULT_LIMIT_MPS2,
        }
    }
}

impl CycleConfig {
    /// The class index of a micro-trip with this mean speed.
    pub fn class_of(&self, mean_kmh: f64) -> usize {
        self.classes
            .iter()
            .position(|c| c.below_kmh.is_none_or(|b| mean_kmh < b))
            .unwrap_or(self.classes.len().saturating_sub(1))
    }

    /// Problems, as (key, sentence).
    pub fn problems(&self) -> Vec<(&'static str, String)> {
        let mut p = vec![];
        if self.classes.is_empty() {
            p.push(("classes", "give at least one class".to_string()));
        }
        let mut last = f64::NEG_INFINITY;
        for (i, c) in self.classes.iter().enumerate() {
            match c.below_kmh {
                Some(b) if b.is_nan() || b <= last => p.push((
                    "classes",
                    format!(
                        "`{}` below_kmh {b} must be above the previous class's",
                        c.name
                    ),
                )),
                Some(b) => last = b,
                None if i + 1 != self.classes.len() => p.push((
                    "classes",
                    format!("only the last class may leave out below_kmh (`{}`)", c.name),
                )),
                None => {}
            }
        }
        if self.candidates == 0 {
            p.push(("candidates", "use at least 1".into()));
        }
        for (key, x) in [
            ("max_accel_mps2", self.max_accel_mps2),
            ("max_decel_mps2", self.max_decel_mps2),
        ] {
            if !(0.1..=10.0).contains(&x) {
                p.push((
                    key,
                    format!("{x} is out of range; use 0.1 to 10 m/s² (default 3.0)"),
                ));
            }
        }
        p
    }

    /// The schedule limits of the written cycle.
    pub fn limits(&self) -> super::cycle_schedule::ScheduleLimits {
        super::cycle_schedule::ScheduleLimits {
            max_accel_mps2: self.max_accel_mps2,
            max_decel_mps2: self.max_decel_mps2,
        }
    }
}

/// One recorded micro-trip offered to the search.
#[derive(Debug, Clone, PartialEq)]
pub struct Trip {
    /// Where it came from (file name) and when (seconds since its session's first fix).
    pub source: String,
    pub start_s: f64,
    pub start_utc_s: Option<f64>,
    /// Smoothed speed at 1 Hz (m/s), idle at the start, a stop at the end.
    pub speeds: Vec<f64>,
    /// Cut by the start or end of its recording: begun or ended on a ramp
    /// (`cycle_schedule`).
    pub ramped: bool,
}

/// The chosen cycle and how it compares with the data set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Built {
    /// Indices into the offered trips, in cycle order.
    pub chosen: Vec<usize>,
    /// Class of each offered trip.
    pub classes: Vec<usize>,
    pub cycle: CycleStats,
    pub data: CycleStats,
    /// Share of time per class, data set and cycle.
    pub class_share_data: Vec<f64>,
    pub class_share_cycle: Vec<f64>,
    pub target_s: f64,
    /// The criterion J of the chosen cycle (from the micro-trips' sums) and of the first
    /// random candidate, for scale.
    pub score: f64,
    pub first_score: f64,
    pub candidates: usize,
    pub improvements_kept: usize,
    pub seed: u64,
}

fn rel(x: Option<f64>, want: Option<f64>) -> f64 {
    match (x, want) {
        (Some(x), Some(w)) if w.abs() > 1e-12 => (x - w).abs() / w.abs(),
        (Some(x), Some(_)) => x.abs(),
        _ => 1.0,
    }
}

/// The criterion J of a candidate's statistics against the data set's.
pub fn score(w: &Weights, c: &CycleStats, d: &CycleStats, target_s: f64) -> f64 {
    w.mean_speed * rel(Some(c.mean_speed_kmh), Some(d.mean_speed_kmh))
        + w.running_speed * rel(c.running_speed_kmh, d.running_speed_kmh)
        + w.idle_share * rel(Some(c.idle_share), Some(d.idle_share))
        + w.accel_share * rel(Some(c.accel_share), Some(d.accel_share))
        + w.decel_share * rel(Some(c.decel_share), Some(d.decel_share))
        + w.cruise_share * rel(Some(c.cruise_share), Some(d.cruise_share))
        + w.creep_share * rel(Some(c.creep_share), Some(d.creep_share))
        + w.rpa * rel(c.rpa_mps2, d.rpa_mps2)
        + w.pke * rel(c.pke_mps2, d.pke_mps2)
        + w.safd * safd_distance(&c.safd, &d.safd)
        + w.duration * rel(Some(c.duration_s), Some(target_s))
}

/// The concatenated 1 Hz trace of `order`.
pub fn assemble(trips: &[Trip], order: &[usize]) -> Vec<f64> {
    order
        .iter()
        .flat_map(|&i| trips[i].speeds.iter().copied())
        .collect()
}

/// Build a cycle of about `target_s` from `trips`. `None` when there is no trip.
pub fn build(trips: &[Trip], cfg: &CycleConfig, target_s: f64, seed: u64) -> Option<Built> {
    if trips.is_empty() || cfg.classes.is_empty() {
        return None;
    }
    let sums: Vec<Sums> = trips.iter().map(|t| Sums::of(&t.speeds)).collect();
    let classes: Vec<usize> = sums
        .iter()
        .map(|s| cfg.class_of(s.stats().mean_speed_kmh))
        .collect();
    let all: Vec<usize> = (0..trips.len()).collect();
    let data = Sums::of(&assemble(trips, &all)).stats();
    let k = cfg.classes.len();
    let mut class_time = vec![0.0; k];
    for (s, &c) in sums.iter().zip(&classes) {
        class_time[c] += s.duration_s;
    }
    let total: f64 = class_time.iter().sum();
    let class_share_data: Vec<f64> = class_time.iter().map(|t| t / total.max(1e-9)).collect();
    let targets: Vec<f64> = class_share_data.iter().map(|s| s * target_s).collect();
    let members: Vec<Vec<usize>> = (0..k)
        .map(|c| (0..trips.len()).filter(|&i| classes[i] == c).collect())
        .collect();
    let eval = |set: &[usize]| {
        let mut s = Sums::default();
        let mut t = vec![0.0; k];
        for &i in set {
            s.add(&sums[i]);
            t[classes[i]] += sums[i].duration_s;
        }
        let shares = t
            .iter()
            .zip(&class_share_data)
            .map(|(x, d)| (x / s.duration_s.max(1e-9) - d).abs());
        score(&cfg.weights, &s.stats(), &data, target_s)
            + cfg.weights.class_shares * 0.5 * shares.sum::<f64>()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best: Option<(f64, Vec<usize>)> = None;
    let mut first_score = f64::NAN;
    for n in 0..cfg.candidates.max(1) {
        let mut set = vec![];
        for (c, m) in members.iter().enumerate() {
            let mut pool = m.clone();
            pool.shuffle(&mut rng);
            let mut t = 0.0;
            for i in pool {
                let d = sums[i].duration_s;
                // Add while it brings the class's time closer to its target.
                if (t + d - targets[c]).abs() < (t - targets[c]).abs() {
                    set.push(i);
                    t += d;
                } else {
                    break;
                }
            }
        }
        let j = eval(&set);
        if n == 0 {
            first_score = j;
        }
        if best.as_ref().is_none_or(|b| j < b.0) {
            best = Some((j, set));
        }
    }
    let (mut j, mut set) = best?;
    // Improve: replace one chosen trip by an unchosen one of the same class.
    let mut kept = 0;
    for _ in 0..cfg.improvements {
        if set.is_empty() {
            break;
        }
        let pos = rng.random_range(0..set.len());
        let c = classes[set[pos]];
        let free: Vec<usize> = members[c]
            .iter()
            .copied()
            .filter(|i| !set.contains(i))
            .collect();
        if free.is_empty() {
            continue;
        }
        let cand = free[rng.random_range(0..free.len())];
        let old = std::mem::replace(&mut set[pos], cand);
        let jj = eval(&set);
        if jj < j {
            j = jj;
            kept += 1;
        } else {
            set[pos] = old;
        }
    }
    set.shuffle(&mut rng);
    let cycle = Sums::of(&assemble(trips, &set)).stats();
    let mut cycle_time = vec![0.0; k];
    for &i in &set {
        cycle_time[classes[i]] += sums[i].duration_s;
    }
    let ct: f64 = cycle_time.iter().sum();
    Some(Built {
        class_share_cycle: cycle_time.iter().map(|t| t / ct.max(1e-9)).collect(),
        chosen: set,
        classes,
        cycle,
        data,
        class_share_data,
        target_s,
        score: j,
        first_score,
        candidates: cfg.candidates.max(1),
        improvements_kept: kept,
        seed,
    })
}

#[cfg(test)]
#[path = "cycle_build_tests.rs"]
mod tests;
