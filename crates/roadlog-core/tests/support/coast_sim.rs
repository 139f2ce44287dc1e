//! Seeded coast-down sessions for the detector and fit, made apart from the project's own
//! simulator: a vehicle of its own, any receiver rate, white or receiver-smoothed speed
//! noise, wind along and across the road (vector drag at constant Cd), a constant grade,
//! and run-to-run gusts. Each run: accelerate to the top speed, hold it 4 s, coast (the
//! truth integrated with RK4 at 1 kHz) to below the bottom speed, turn round.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roadlog_core::analysis::coastdown::{CoastDown, CoastRun, CoastSet};
use roadlog_core::analysis::setup::{CoastdownConfig, Vehicle};
use roadlog_core::analysis::smooth::{Raw, Smoother};

/// The true vehicle.
#[derive(Debug, Clone, Copy)]
pub struct Truth {
    pub mass_kg: f64,
    /// m_eff / m.
    pub inertia_factor: f64,
    pub crr: f64,
    pub cd: f64,
    pub area_m2: f64,
}

pub const THREE_WHEELER: Truth = Truth {
    mass_kg: 630.0,
    inertia_factor: 1.05,
    crr: 0.0135,
    cd: 0.55,
    area_m2: 1.9,
};

pub const HEAVY_DRAGGY: Truth = Truth {
    mass_kg: 4000.0,
    inertia_factor: 1.03,
    crr: 0.007,
    cd: 0.8,
    area_m2: 5.5,
};

const RHO: f64 = 1.2;
const G: f64 = 9.81;

/// One kind of session.
#[derive(Debug, Clone, Copy)]
pub struct Case {
    pub name: &'static str,
    pub truth: Truth,
    pub rate_hz: f64,
    /// 1-σ speed error (m/s) and its correlation time (s; 0: white).
    pub noise_mps: f64,
    pub noise_tau_s: f64,
    /// Head wind on the first direction (m/s) and the wind across the road.
    pub wind_along_mps: f64,
    pub wind_cross_mps: f64,
    /// Run-to-run change of the along-road wind (1 σ, m/s).
    pub gust_mps: f64,
    /// Rise over run, climbing on the first direction.
    pub grade: f64,
    pub pairs: usize,
    pub v_top_kmh: f64,
    pub v_bottom_kmh: f64,
    /// An anemometer on the vehicle reports the air speed along it with each fix (0.1 m/s
    /// of noise).
    pub anemometer: bool,
}

impl Case {
    pub const fn flat(name: &'static str, rate_hz: f64, noise_mps: f64) -> Case {
        Case {
            name,
            truth: THREE_WHEELER,
            rate_hz,
            noise_mps,
            noise_tau_s: 0.0,
            wind_along_mps: 0.0,
            wind_cross_mps: 0.0,
            gust_mps: 0.0,
            grade: 0.0,
            pairs: 3,
            v_top_kmh: 50.0,
            v_bottom_kmh: 10.0,
            anemometer: false,
        }
    }
}

/// Standard normal draw (Box–Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = rng.random::<f64>().max(1e-300);
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// The session's receiver samples, each with the anemometer's air speed when it has one.
pub fn session(c: &Case, seed: u64) -> Vec<(Raw, Option<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let tr = c.truth;
    let m_eff = tr.mass_kg * tr.inertia_factor;
    let half_rho_cda = 0.5 * RHO * tr.cd * tr.area_m2;
    let theta = c.grade.atan();
    let dt = 0.001;
    let period = 1.0 / c.rate_hz;
    let phi = if c.noise_tau_s > 0.0 {
        (-period / c.noise_tau_s).exp()
    } else {
        0.0
    };
    let (mut t, mut v, mut next_sample) = (0.0f64, 20.0 / 3.6, 0.0f64);
    let mut err = normal(&mut rng) * c.noise_mps;
    let mut out = vec![];
    for run in 0..2 * c.pairs {
        let sign = if run % 2 == 0 { 1.0 } else { -1.0 };
        let heading = if run % 2 == 0 { 60.0 } else { 240.0 };
        let wind = sign * (c.wind_along_mps + c.gust_mps * normal(&mut rng));
        let accel = |v: f64| {
            let along = v + wind;
            let air = (along * along + c.wind_cross_mps * c.wind_cross_mps).sqrt();
            let f = tr.mass_kg * G * (tr.crr * theta.cos() + sign * theta.sin())
                + half_rho_cda * air * along;
            -f / m_eff
        };
        // 0 accelerate, 1 hold, 2 coast.
        let (mut phase, mut hold_until) = (0, 0.0);
        loop {
            match phase {
                0 => {
                    v += 1.0 * dt;
                    if v >= c.v_top_kmh / 3.6 {
                        phase = 1;
                        hold_until = t + 4.0;
                    }
                }
                1 if t >= hold_until => phase = 2,
                1 => {}
                _ => {
                    let k1 = accel(v);
                    let k2 = accel(v + 0.5 * dt * k1);
                    let k3 = accel(v + 0.5 * dt * k2);
                    let k4 = accel(v + dt * k3);
                    v += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                    if v <= c.v_bottom_kmh / 3.6 {
                        break;
                    }
                }
            }
            t += dt;
            if t + 1e-9 >= next_sample {
                next_sample += period;
                err = phi * err + (1.0 - phi * phi).sqrt() * c.noise_mps * normal(&mut rng);
                let vz_noise = 0.05 * normal(&mut rng);
                let air = c.anemometer.then(|| v + wind + 0.1 * normal(&mut rng));
                out.push((
                    Raw {
                        t_s: 1000.0 + t,
                        v_mps: (v + err).max(0.0),
                        grade: sign * c.grade + vz_noise / v.max(1.0),
                        heading_deg: Some(heading + 0.3 * normal(&mut rng)),
                        brake: Some(false),
                        speed_acc_mps: None,
                    },
                    air,
                ));
            }
        }
    }
    out
}

/// The configured vehicle the analysis gets: the true mass, a rough guess of the rest.
pub fn configured(tr: &Truth) -> Vehicle {
    Vehicle {
        mass_vehicle_kg: tr.mass_kg,
        mass_payload_kg: 0.0,
        rotational_inertia_factor: tr.inertia_factor,
        crr: tr.crr * 1.25,
        cd: tr.cd * 0.8,
        frontal_area_m2: tr.area_m2,
        air_density_kgpm3: RHO,
        g_mps2: G,
        wind_mps: 0.0,
        ..Vehicle::default()
    }
}

/// The detector and fit over one session.
pub fn analyse(c: &Case, seed: u64, cfg: CoastdownConfig) -> (CoastSet, Vec<CoastRun>) {
    let mut coast = CoastDown::new(configured(&c.truth), cfg);
    let mut smoother = Smoother::default();
    let mut kin = vec![];
    for (r, air) in session(c, seed) {
        if let Some(a) = air {
            coast.on_air_speed(r.t_s, a);
        }
        smoother.push(r, &mut kin);
        for k in kin.drain(..) {
            coast.push(&k);
        }
    }
    smoother.flush(&mut kin);
    for k in kin.drain(..) {
        coast.push(&k);
    }
    coast.finish();
    (coast.set(), coast.runs().to_vec())
}

/// Relative error in percent.
pub fn err_pct(x: f64, truth: f64) -> f64 {
    (x / truth - 1.0) * 100.0
}

/// The study's cases: the four of issue 31 first (flat 100 Hz; 10 Hz noisy; wind + grade;
/// a heavy, draggy vehicle), then other rates, receiver-smoothed noise, gusts and a
/// crosswind.
pub fn study_cases() -> Vec<Case> {
    let noisy = |name, rate| Case::flat(name, rate, 0.05);
    vec![
        Case::flat("flat, 100 Hz, 0.02 m/s", 100.0, 0.02),
        noisy("flat, 10 Hz, 0.05 m/s", 10.0),
        Case {
            wind_along_mps: 2.0,
            grade: 0.005,
            ..noisy("2 m/s along-road wind + 0.5 % grade, 10 Hz, 0.05 m/s", 10.0)
        },
        Case {
            truth: HEAVY_DRAGGY,
            v_top_kmh: 80.0,
            ..noisy("heavy, draggy (4 t, Cd·A 4.4 m²), 10 Hz, 0.05 m/s", 10.0)
        },
        noisy("flat, 20 Hz, 0.05 m/s", 20.0),
        noisy("flat, 25 Hz, 0.05 m/s", 25.0),
        noisy("flat, 50 Hz, 0.05 m/s", 50.0),
        Case {
            noise_tau_s: 0.3,
            ..noisy(
                "flat, 10 Hz, 0.05 m/s smoothed by the receiver (τ 0.3 s)",
                10.0,
            )
        },
        Case {
            wind_along_mps: 2.0,
            gust_mps: 0.3,
            ..noisy(
                "2 m/s wind changing 0.3 m/s run to run, 10 Hz, 0.05 m/s",
                10.0,
            )
        },
        Case {
            wind_along_mps: 2.0,
            gust_mps: 0.3,
            anemometer: true,
            ..noisy("the same with an anemometer mapped (0.1 m/s noise)", 10.0)
        },
        Case {
            wind_cross_mps: 2.0,
            ..noisy("2 m/s crosswind, 10 Hz, 0.05 m/s", 10.0)
        },
    ]
}
