//! Small numerical tools for the coast-down fit: the coasting vehicle's speed by integrating
//! `m_eff·dv/dt = −(f0 + f1·v + f2·v²) − m·g·sin θ` (RK4 between sample times), the analytic
//! coast time of the same equation (θ = 0), a Levenberg–Marquardt least-squares solver for a
//! handful of parameters, and ordinary least squares for the band forces.
//!
//! Written here because the fit has 3–4 parameters and needs no matrix library; an external
//! optimisation crate would add more than it saves.

/// Road-load coefficients: F = f0 + f1·v + f2·v² (N, v in m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadLoad {
    pub f0: f64,
    pub f1: f64,
    pub f2: f64,
}

/// Model speeds at the times `t` from `v0` at `t[0]`, with `sin_theta[i]` held over each step.
pub fn coast_speeds(
    rl: RoadLoad,
    v0: f64,
    t: &[f64],
    sin_theta: &[f64],
    m_eff: f64,
    m_g: f64,
) -> Vec<f64> {
    coast_speeds_in_wind(rl, |_| 0.0, v0, t, sin_theta, m_eff, m_g)
}

/// [`coast_speeds`] in a head wind `w(i)` (m/s, held over each step like the grade): the drag
/// is `f2·(v + w)·|v + w|`, so a tail wind faster than the vehicle pushes it.
pub fn coast_speeds_in_wind(
    rl: RoadLoad,
    w: impl Fn(usize) -> f64,
    v0: f64,
    t: &[f64],
    sin_theta: &[f64],
    m_eff: f64,
    m_g: f64,
) -> Vec<f64> {
    let mut out = Vec::with_capacity(t.len());
    let mut v = v0;
    out.push(v);
    for i in 1..t.len() {
        let h = t[i] - t[i - 1];
        let s = sin_theta[i - 1];
        let w = w(i - 1);
        let f = |v: f64| -(rl.f0 + rl.f1 * v + rl.f2 * (v + w) * (v + w).abs() + m_g * s) / m_eff;
        let k1 = f(v);
        let k2 = f(v + 0.5 * h * k1);
        let k3 = f(v + 0.5 * h * k2);
        let k4 = f(v + h * k3);
        v += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        out.push(v);
    }
    out
}

/// Time to coast from `v1` down to `v2` on a level road (closed form; needs 4·f0·f2 > f1²).
pub fn coast_time(m_eff: f64, rl: RoadLoad, v1: f64, v2: f64) -> Option<f64> {
    if rl.f0 == 0.0 && rl.f1 == 0.0 && rl.f2 > 0.0 {
        // Pure quadratic drag: dv/dt = −f2·v²/m.
        return Some(m_eff / rl.f2 * (1.0 / v2 - 1.0 / v1));
    }
    let q2 = 4.0 * rl.f0 * rl.f2 - rl.f1 * rl.f1;
    if q2 <= 0.0 || rl.f2 <= 0.0 {
        return None;
    }
    let q = q2.sqrt();
    let at = |v: f64| ((2.0 * rl.f2 * v + rl.f1) / q).atan();
    Some(2.0 * m_eff / q * (at(v1) - at(v2)))
}

/// Solve `a·x = b` (n ≤ 8) by Gaussian elimination with partial pivoting.
pub fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        let (top, rest) = a.split_at_mut(c + 1);
        let pivot = &top[c];
        for (i, row) in rest.iter_mut().enumerate() {
            let f = row[c] / pivot[c];
            for (x, p) in row[c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * p;
            }
            b[c + 1 + i] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for c in (0..n).rev() {
        let s: f64 = (c + 1..n).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Outcome of a least-squares fit.
#[derive(Debug, Clone, PartialEq)]
pub struct LmResult {
    pub params: Vec<f64>,
    /// Root-mean-square residual.
    pub rmse: f64,
    pub iterations: usize,
    pub converged: bool,
}

/// Levenberg–Marquardt on `residuals(p)` with forward-difference Jacobian steps `h`.
pub fn levenberg_marquardt<F: Fn(&[f64]) -> Vec<f64>>(
    residuals: F,
    start: &[f64],
    h: &[f64],
    max_iter: usize,
) -> LmResult {
    let n = start.len();
    let mut p = start.to_vec();
    let mut r = residuals(&p);
    let ss = |r: &[f64]| r.iter().map(|x| x * x).sum::<f64>();
    let mut cost = ss(&r);
    let mut lambda = 1e-3;
    let mut converged = false;
    let mut it = 0;
    while it < max_iter {
        it += 1;
        // Jacobian columns.
        let mut j = Vec::with_capacity(n);
        for k in 0..n {
            let mut q = p.clone();
            q[k] += h[k];
            let rk = residuals(&q);
            j.push(
                rk.iter()
                    .zip(&r)
                    .map(|(a, b)| (a - b) / h[k])
                    .collect::<Vec<_>>(),
            );
        }
        let mut jtj = vec![vec![0.0; n]; n];
        let mut jtr = vec![0.0; n];
        for a in 0..n {
            for b in 0..=a {
                let s: f64 = j[a].iter().zip(&j[b]).map(|(x, y)| x * y).sum();
                jtj[a][b] = s;
                jtj[b][a] = s;
            }
            jtr[a] = -j[a].iter().zip(&r).map(|(x, y)| x * y).sum::<f64>();
        }
        let mut improved = false;
        for _ in 0..12 {
            let mut m = jtj.clone();
            for (d, row) in m.iter_mut().enumerate() {
                row[d] += lambda * jtj[d][d].max(1e-12);
            }
            let Some(step) = solve(m, jtr.clone()) else {
                lambda *= 10.0;
                continue;
            };
            let q: Vec<f64> = p.iter().zip(&step).map(|(a, b)| a + b).collect();
            let rq = residuals(&q);
            let cq = ss(&rq);
            if cq.is_finite() && cq < cost {
                let rel = (cost - cq) / cost.max(1e-300);
                let small_step = step
                    .iter()
                    .zip(&q)
                    .all(|(s, v)| s.abs() <= 1e-9 * v.abs().max(1e-6));
                p = q;
                r = rq;
                cost = cq;
                lambda = (lambda / 10.0).max(1e-12);
                improved = true;
                if rel < 1e-12 || small_step {
                    converged = true;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            // No downhill step at any damping: at the minimum (to working precision).
            converged = true;
        }
        if converged {
            break;
        }
    }
    LmResult {
        rmse: (cost / r.len().max(1) as f64).sqrt(),
        params: p,
        iterations: it,
        converged,
    }
}

/// Standard errors of a least-squares fit's parameters at `p` (the minimum): the square roots
/// of the diagonal of `s²·(JᵀJ)⁻¹·(1 + ρ)/(1 − ρ)`, with `J` the forward-difference Jacobian
/// (steps `h`), `s² = Σr²/(n − k)` and ρ the residuals' lag-1 autocorrelation (clamped to
/// 0…0.95): the AR(1) effective-sample-size correction, since GNSS speed errors are
/// correlated from sample to sample (the receiver smooths them) and independent-residual
/// errors would be optimistic. `None` when `JᵀJ` is singular or there are no spare degrees
/// of freedom.
pub fn standard_errors<F: Fn(&[f64]) -> Vec<f64>>(
    residuals: F,
    p: &[f64],
    h: &[f64],
) -> Option<Vec<f64>> {
    let k = p.len();
    let r = residuals(p);
    let n = r.len();
    if n <= k {
        return None;
    }
    let j: Vec<Vec<f64>> = (0..k)
        .map(|c| {
            let mut q = p.to_vec();
            q[c] += h[c];
            residuals(&q)
                .iter()
                .zip(&r)
                .map(|(a, b)| (a - b) / h[c])
                .collect()
        })
        .collect();
    let jtj: Vec<Vec<f64>> = (0..k)
        .map(|a| {
            (0..k)
                .map(|b| j[a].iter().zip(&j[b]).map(|(x, y)| x * y).sum())
                .collect()
        })
        .collect();
    let ss = r.iter().map(|x| x * x).sum::<f64>();
    let rho = if ss > 0.0 {
        (r.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / ss).clamp(0.0, 0.95)
    } else {
        0.0
    };
    let s2 = ss / (n - k) as f64 * (1.0 + rho) / (1.0 - rho);
    (0..k)
        .map(|c| {
            let mut e = vec![0.0; k];
            e[c] = 1.0;
            let col = solve(jtj.clone(), e)?;
            let v = s2 * col[c];
            (v.is_finite() && v >= 0.0).then(|| v.sqrt())
        })
        .collect()
}

/// Ordinary least squares `y ≈ X·β` (columns of X given as rows of `x`).
pub fn least_squares(x: &[Vec<f64>], y: &[f64]) -> Option<Vec<f64>> {
    let n = x.first()?.len();
    if y.len() < n {
        return None;
    }
    let mut a = vec![vec![0.0; n]; n];
    let mut b = vec![0.0; n];
    for (row, yi) in x.iter().zip(y) {
        for i in 0..n {
            b[i] += row[i] * yi;
            for k in 0..n {
                a[i][k] += row[i] * row[k];
            }
        }
    }
    solve(a, b)
}

/// The mean and the sample standard deviation (n − 1) of at least two values.
pub fn mean_sd(x: &[f64]) -> Option<(f64, f64)> {
    if x.len() < 2 {
        return None;
    }
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    Some((
        m,
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
    ))
}

/// Two-sided 95 % Student t for `n` samples (n − 1 degrees of freedom).
pub fn student_t95(n: usize) -> f64 {
    const T: [f64; 14] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145,
    ];
    match n {
        0 | 1 => f64::INFINITY,
        n if n - 2 < T.len() => T[n - 2],
        _ => 1.96,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 40 CFR 86.529-98 motorcycle road-load table: F = A + C·V² (V km/h), the 70→60 km/h
    /// coast time of the equivalent inertia, to 0.05 s (the reference reproduces it to 0.01).
    #[test]
    fn epa_motorcycle_table_coast_times() {
        let rows = [
            (100.0, 0.0, 0.0224, 2.95),
            (200.0, 8.69, 0.0252, 4.85),
            (300.0, 17.43, 0.0279, 6.18),
            (340.0, 20.92, 0.0290, 6.60),
        ];
        for (m, a, c, want) in rows {
            // C is per (km/h)²: per (m/s)² multiply by 3.6².
            let rl = RoadLoad {
                f0: a,
                f1: 0.0,
                f2: c * 3.6 * 3.6,
            };
            let t = coast_time(m, rl, 70.0 / 3.6, 60.0 / 3.6).unwrap();
            assert!((t - want).abs() < 0.05, "{m} kg: {t} s, table {want} s");
            // The integrator agrees with the closed form.
            let ts: Vec<f64> = (0..=10_000).map(|i| i as f64 * t / 10_000.0).collect();
            let v = coast_speeds(rl, 70.0 / 3.6, &ts, &vec![0.0; ts.len()], m, 0.0);
            assert!((v.last().unwrap() - 60.0 / 3.6).abs() < 1e-6, "{m}");
        }
    }

    #[test]
    fn lm_recovers_road_load_from_a_clean_coast() {
        let (m_eff, truth) = (
            714.0,
            RoadLoad {
                f0: 74.85,
                f1: 0.0,
                f2: 0.6009,
            },
        );
        let t: Vec<f64> = (0..2500).map(|i| i as f64 * 0.01).collect();
        let s = vec![0.0; t.len()];
        let v = coast_speeds(truth, 15.0, &t, &s, m_eff, 0.0);
        let fit = levenberg_marquardt(
            |p| {
                let rl = RoadLoad {
                    f0: p[1],
                    f1: 0.0,
                    f2: p[2],
                };
                coast_speeds(rl, p[0], &t, &s, m_eff, 0.0)
                    .iter()
                    .zip(&v)
                    .map(|(a, b)| a - b)
                    .collect()
            },
            &[14.0, 40.0, 0.3],
            &[1e-5, 1e-4, 1e-6],
            100,
        );
        assert!(fit.converged);
        assert!((fit.params[1] - 74.85).abs() < 1e-3, "{:?}", fit.params);
        assert!((fit.params[2] - 0.6009).abs() < 1e-5, "{:?}", fit.params);
    }

    #[test]
    fn standard_errors_of_a_straight_line_match_the_textbook() {
        // y = a + b·x with known residuals: se(b) = s/√Σ(x−x̄)², se(a) = s·√(1/n + x̄²/Sxx).
        let x: Vec<f64> = (0..20).map(f64::from).collect();
        let noise =
            |i: usize| if i.is_multiple_of(2) { 0.1 } else { -0.1 } * (1.0 + (i % 3) as f64);
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, &x)| 2.0 + 0.5 * x + noise(i))
            .collect();
        let fit = least_squares(&x.iter().map(|&x| vec![1.0, x]).collect::<Vec<_>>(), &y).unwrap();
        let res = |p: &[f64]| -> Vec<f64> {
            x.iter().zip(&y).map(|(x, y)| p[0] + p[1] * x - y).collect()
        };
        let se = standard_errors(res, &fit, &[1e-6, 1e-6]).unwrap();
        let n = x.len() as f64;
        let xm = x.iter().sum::<f64>() / n;
        let sxx: f64 = x.iter().map(|v| (v - xm).powi(2)).sum();
        let s2 = res(&fit).iter().map(|r| r * r).sum::<f64>() / (n - 2.0);
        let (want_a, want_b) = ((s2 * (1.0 / n + xm * xm / sxx)).sqrt(), (s2 / sxx).sqrt());
        assert!(
            (se[0] - want_a).abs() < 1e-6 * want_a.max(1.0),
            "{se:?} vs {want_a}"
        );
        assert!(
            (se[1] - want_b).abs() < 1e-6 * want_b.max(1.0),
            "{se:?} vs {want_b}"
        );
    }

    #[test]
    fn solver_and_least_squares() {
        let x = solve(vec![vec![2.0, 1.0], vec![1.0, 3.0]], vec![3.0, 5.0]).unwrap();
        assert!((x[0] - 0.8).abs() < 1e-12 && (x[1] - 1.4).abs() < 1e-12);
        assert!(solve(vec![vec![1.0, 2.0], vec![2.0, 4.0]], vec![1.0, 2.0]).is_none());
        let rows: Vec<Vec<f64>> = (0..5).map(|i| vec![1.0, i as f64]).collect();
        let y: Vec<f64> = (0..5).map(|i| 2.0 + 3.0 * i as f64).collect();
        let b = least_squares(&rows, &y).unwrap();
        assert!((b[0] - 2.0).abs() < 1e-9 && (b[1] - 3.0).abs() < 1e-9);
    }
}
