//! The set: the pairs' joint fits (or, without a pair, the single runs) averaged, with their
//! precision, the along-road wind, the 95 % intervals and the driver's guidance.
//!
//! **Intervals.** `crr_ci95`, `cd_ci95` and `wind_ci95_mps` are Student-t intervals of the
//! mean over the pairs, `t95(n)/√n · s`, with `s` the pairs' standard deviation but never
//! below the one the pair fits' covariances imply (three pairs can agree by chance closer
//! than their noise allows): each pair's own wind estimate corrects its own f0, so the
//! wind's uncertainty is in the pairs' scatter and widens Crr's interval with it. Intervals from
//! the fits' covariances are not given: even widened for autocorrelated residuals they
//! held the truth in only 85 % of flat 100 Hz sessions and 22 % with a wind changing from
//! run to run (the simulation study in docs/analyses.md); the covariance's standard errors
//! stay on each run and pair (`fit_se`, `se`) as the noise floor of the guidance.

use super::{CoastDown, CoastRun, CoastSet, Coefficients, fit, guidance, heading_diff};

/// One value per group the set averages (a pair, or a single run without pairs).
struct Column {
    f0: Vec<f64>,
    f1: Vec<f64>,
    f2: Vec<f64>,
    /// Standard errors of f0 and f2 per group (`None` when any is missing).
    se0: Option<Vec<f64>>,
    se2: Option<Vec<f64>>,
}

impl CoastDown {
    fn run(&self, index: usize) -> Option<&CoastRun> {
        self.runs.iter().find(|r| r.index == index)
    }

    /// The values the set averages: the pair fits, or each valid run's fit without pairs.
    fn column(&self, valid: &[&CoastRun]) -> Column {
        let fits: Vec<(Coefficients, Option<Coefficients>)> = if self.pairs.is_empty() {
            valid
                .iter()
                .filter_map(|r| Some((r.fit?, r.fit_se)))
                .collect()
        } else {
            self.pairs
                .iter()
                .map(|p| {
                    let c = Coefficients {
                        f0_n: p.f0_n,
                        f1_n_per_mps: p.f1_n_per_mps,
                        f2_n_per_mps2: p.f2_n_per_mps2,
                    };
                    (c, p.se)
                })
                .collect()
        };
        Column {
            f0: fits.iter().map(|(c, _)| c.f0_n).collect(),
            f1: fits.iter().map(|(c, _)| c.f1_n_per_mps).collect(),
            f2: fits.iter().map(|(c, _)| c.f2_n_per_mps2).collect(),
            se0: fits.iter().map(|(_, e)| Some(e.as_ref()?.f0_n)).collect(),
            se2: fits
                .iter()
                .map(|(_, e)| Some(e.as_ref()?.f2_n_per_mps2))
                .collect(),
        }
    }

    /// Each pair's wind, counted against the first pair's first heading (a pair driven the
    /// other way round has its sign turned), and that heading.
    fn winds(&self) -> (Vec<f64>, Option<f64>) {
        let heading = |i: usize| self.run(i).and_then(|r| r.heading_deg);
        let reference = self.pairs.first().and_then(|p| heading(p.runs[0]));
        let winds = self
            .pairs
            .iter()
            .map(|p| match (reference, heading(p.runs[0])) {
                (Some(r), Some(h)) if heading_diff(r, h) > 90.0 => -p.wind_mps,
                _ => p.wind_mps,
            })
            .collect();
        (winds, reference)
    }

    /// The time-in-band cross-check over the same groups: (f0, f2) means.
    fn time_in_band_means(&self, valid: &[&CoastRun]) -> (Option<f64>, Option<f64>) {
        let groups: Vec<Vec<&CoastRun>> = if self.pairs.is_empty() {
            valid.iter().map(|r| vec![*r]).collect()
        } else {
            self.pairs
                .iter()
                .filter_map(|p| Some(vec![self.run(p.runs[0])?, self.run(p.runs[1])?]))
                .collect()
        };
        let of = |f: &dyn Fn(&Coefficients) -> f64| -> Option<f64> {
            let per: Vec<f64> = groups
                .iter()
                .filter_map(|g| {
                    let xs: Option<Vec<f64>> = g
                        .iter()
                        .map(|r| Some(f(r.time_in_band.as_ref()?)))
                        .collect();
                    mean(&xs?)
                })
                .collect();
            mean(&per)
        };
        (of(&|c| c.f0_n), of(&|c| c.f2_n_per_mps2))
    }

    /// The set's road load from the runs so far.
    pub fn set(&self) -> CoastSet {
        let valid: Vec<&CoastRun> = self.runs.iter().filter(|r| r.valid).collect();
        let paired = !self.pairs.is_empty();
        let col = self.column(&valid);
        let precision = |x: &[f64]| Some(ci95(x)? / mean(x)?.abs() * 100.0);
        let p = match (precision(&col.f0), precision(&col.f2)) {
            (Some(a), Some(b)) => Some(a.max(b)),
            _ => None,
        };
        let mg = self.v.total_mass_kg() * self.v.g_mps2;
        let half_rho_a = 0.5 * self.v.air_density_kgpm3 * self.v.frontal_area_m2;
        let (f0, f2) = (mean(&col.f0), mean(&col.f2));
        let (tib0, tib2) = self.time_in_band_means(&valid);
        let n_pairs = self.pairs.len();
        let accepted =
            n_pairs >= self.cfg.min_pairs && p.is_some_and(|p| p <= self.cfg.max_precision_pct);
        let fitted_f1 = self.cfg.fit_f1;
        let (winds, wind_heading) = self.winds();
        let wind_se: Option<Vec<f64>> = self.pairs.iter().map(|p| p.wind_se_mps).collect();
        let waiting = self.waiting.as_ref().and_then(|w| self.run(w.index));
        let diffs = |f: fn(&Coefficients) -> f64| -> Option<Vec<f64>> {
            self.pairs
                .iter()
                .map(|p| Some(f(&self.run(p.runs[0])?.fit?) - f(&self.run(p.runs[1])?.fit?)))
                .collect()
        };
        let scatter = |x: &[f64], d: Option<Vec<f64>>, se: &Option<Vec<f64>>| {
            paired
                .then(|| guidance::scatter(x, d, se.clone()))
                .flatten()
        };
        let guidance = guidance::advise(&guidance::SetState {
            valid_runs: valid.len(),
            waiting,
            pairs: n_pairs,
            scatter: [
                scatter(&col.f0, diffs(|c| c.f0_n), &col.se0),
                scatter(&col.f2, diffs(|c| c.f2_n_per_mps2), &col.se2),
            ],
            accepted,
            min_pairs: self.cfg.min_pairs,
            max_precision_pct: self.cfg.max_precision_pct,
        });
        let candidates = self.runs.len() + self.not_runs.values().sum::<usize>();
        CoastSet {
            candidates,
            candidate_reasons: self.not_runs.clone(),
            grade: self.cfg.grade.name().into(),
            wind_mps: mean(&winds),
            wind_ci95_mps: ci95_floored(&winds, wind_se.as_deref()),
            wind_heading_deg: wind_heading,
            pair_fits: self.pairs.clone(),
            valid_runs: valid.len(),
            pairs: n_pairs,
            paired,
            f0_n: f0,
            f1_n_per_mps: mean(&col.f1),
            f2_n_per_mps2: f2,
            crr: f0.map(|f| f / mg),
            cd: f2.map(|f| f / half_rho_a),
            precision_pct: p,
            crr_ci95: ci95_floored(&col.f0, col.se0.as_deref()).map(|h| h / mg),
            cd_ci95: ci95_floored(&col.f2, col.se2.as_deref()).map(|h| h / half_rho_a),
            f1_ci95_n_per_mps: fitted_f1.then(|| ci95(&col.f1)).flatten(),
            f1_significant: fitted_f1
                .then(|| Some(mean(&col.f1)?.abs() > ci95(&col.f1)?))
                .flatten(),
            time_in_band_crr: tib0.map(|f| f / mg),
            time_in_band_cd: tib2.map(|f| f / half_rho_a),
            accepted,
            rule: format!(
                "at least {} opposite-direction pairs and precision t95/sqrt(n)*s/mean <= {} % for f0 and f2",
                self.cfg.min_pairs, self.cfg.max_precision_pct
            ),
            guidance: Some(guidance),
        }
    }
}

/// The mean of some values, `None` for none.
fn mean(x: &[f64]) -> Option<f64> {
    (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64)
}

/// [`ci95`] with `s` at least the root-mean-square of the values' standard errors `se` (one
/// per value, when every value has one).
fn ci95_floored(x: &[f64], se: Option<&[f64]>) -> Option<f64> {
    let (_, sd) = fit::mean_sd(x)?;
    let floor = se.filter(|e| e.len() == x.len()).map_or(0.0, |e| {
        (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt()
    });
    Some(fit::student_t95(x.len()) / (x.len() as f64).sqrt() * sd.max(floor))
}

/// The 95 % half-width of the mean of `x` (Student t: t95(n)/√n · s), in the values' unit;
/// `None` below two values.
fn ci95(x: &[f64]) -> Option<f64> {
    let (_, sd) = fit::mean_sd(x)?;
    Some(fit::student_t95(x.len()) / (x.len() as f64).sqrt() * sd)
}
