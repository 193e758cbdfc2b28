//! The paper objective: each reported value's weighted residual, a smooth hinge on the trends'
//! margins and the torque bound, as one residual vector for Levenberg-Marquardt
//! ([`PaperObjective`], with its finite-difference Jacobian).

use super::*;

/// Margins of the trend criteria as scaled residuals (<= 0: the criterion holds there).
pub(super) fn trend_margins(m: &Measurements) -> Vec<f64> {
    let mut out = Vec::new();
    for r in &m.mode1 {
        let (f, u) = (&r.fe, &r.ru);
        let d = f.p0 - f.active_end_discharge;
        let c = f.active_end_charge - f.active_end_discharge;
        // Fig. 19: d >= c - tie at 1.5 s, d > c + tie otherwise
        out.push(if rows::fig19_is_tie(r.ta) {
            (c - TIE_BAR - d) / TIE_BAR
        } else {
            (c + TIE_BAR - d) / TIE_BAR
        });
        // Fig. 18: radial/ulnar pressures within 0.15 bar of flexion/extension ones
        for (a, b) in [
            (f.active_end_discharge, u.active_end_discharge),
            (f.active_end_charge, u.active_end_charge),
            (f.blocked_end_discharge, u.blocked_end_discharge),
            (f.blocked_end_charge, u.blocked_end_charge),
        ] {
            out.push((a - b).abs() / TIE_BAR - 1.0);
        }
    }
    // Sect. 7.4: the largest mode-2 torque in 2.7-3.3 N m, and no experiment above 4 N m
    out.push((rows::mode2_max_torque(m) - 3.0).abs() / 0.3 - 1.0);
    out
}

/// Weight of the 4 N·m limit's hinge in the objective: a set over the limit costs up to this
/// many misses, so the polish pulls a strong set under it.
pub(super) const TORQUE_WEIGHT: f64 = 3.0;

/// Weight of the plain residual beside its hinge.
pub(super) const PLAIN_WEIGHT: f64 = 0.1;

/// Smoothing of the hinge (in units of the tolerance).
pub(super) const HINGE_SMOOTHING: f64 = 0.05;

/// Steepness of the hinge: a row 0.3 outside its band costs half a miss.
pub(super) const HINGE_SCALE: f64 = 3.0;

/// Where the hinge starts, a little inside the band (|r| = 0.95), so that the optimum does not
/// sit on the edge.
pub(super) const HINGE_START: f64 = 0.95;

/// Residual used for a value pamexo could not compute.
pub(super) const MISSING: f64 = 10.0;

/// Smooth max(x, 0).
pub(super) fn hinge(x: f64) -> f64 {
    0.5 * (x + (x * x + HINGE_SMOOTHING * HINGE_SMOOTHING).sqrt())
}

/// The bounded loss in least-squares form, v² = x² / (1 + x²): about x² near 0 and tending to
/// 1 far out, so a row far outside its band costs about one "miss" and cannot drag the rest
/// (the sum over the hinges is a smooth count of the misses).
pub(super) fn bounded(x: f64) -> f64 {
    x / (1.0 + x * x).sqrt()
}

/// The least-squares vector of the objective: per row the bounded hinge on |r| - 0.95 and a
/// bounded plain term (at most 0.1, so the count comes first); per trend margin a bounded
/// hinge.
pub(super) fn objective_vector(
    rows: &[TargetResidual],
    margins: &[f64],
    torque: f64,
    out: &mut Vec<f64>,
) {
    out.clear();
    for t in rows {
        let r = if t.weighted.is_finite() {
            t.weighted
        } else {
            MISSING
        };
        out.push(bounded(HINGE_SCALE * hinge(r.abs() - HINGE_START)));
        out.push(PLAIN_WEIGHT * bounded(r / 3.0));
    }
    for &g in margins {
        out.push(bounded(
            HINGE_SCALE * hinge(if g.is_finite() { g + 0.05 } else { MISSING }),
        ));
    }
    let over = (torque - TORQUE_LIMIT_N_M) / 0.3;
    out.push(
        TORQUE_WEIGHT
            * bounded(
                HINGE_SCALE
                    * hinge(if over.is_finite() {
                        over + 0.05
                    } else {
                        MISSING
                    }),
            ),
    );
}

/// Evaluates the paper objective at parameter values.
pub struct PaperObjective<'a> {
    pub(super) base: &'a ScenarioSpec,
    pub(super) params: &'a [Parameter],
    pub(super) paper: &'a PaperResults,
    pub(super) error: Mutex<Option<String>>,
    pub(super) groups: Vec<Vec<crate::experiments::Group>>,
}

impl<'a> PaperObjective<'a> {
    /// The objective of `params` on `base` (a reproduction spec) against `paper`.
    pub fn new(base: &'a ScenarioSpec, params: &'a [Parameter], paper: &'a PaperResults) -> Self {
        PaperObjective {
            base,
            params,
            paper,
            error: Mutex::new(None),
            groups: params.iter().map(|p| affected_groups(&p.key)).collect(),
        }
    }

    pub(super) fn setup(&self, values: &[f64]) -> Result<Setup, String> {
        let spec = apply(self.base, self.params, values)?;
        Ok(Setup::unchecked(spec))
    }

    /// Every experiment at `values`.
    pub fn measure(&self, values: &[f64]) -> Result<Measurements, String> {
        Measurements::run(&self.setup(values)?, false)
    }

    /// The score, the objective vector and the value rows' scaled residuals of a measurement.
    pub(super) fn assess(
        &self,
        m: &Measurements,
        vector: &mut Vec<f64>,
    ) -> (Score, Vec<TargetResidual>) {
        let outcome = Outcome::rows(self.paper, m);
        let rows = residuals_of(self.paper, &outcome);
        objective_vector(&rows, &trend_margins(m), m.largest_torque(), vector);
        let score = Score {
            torque_held: m.holds_torque_limit(),
            within: rows.iter().filter(|r| r.weighted.abs() <= 1.0).count(),
            trends: outcome.trends.values().filter(|t| t.0).count(),
            cost: 0.5 * vector.iter().map(|v| v * v).sum::<f64>(),
        };
        (score, rows)
    }

    /// The score and objective vector of a measurement.
    pub fn score(&self, m: &Measurements, vector: &mut Vec<f64>) -> Score {
        self.assess(m, vector).0
    }

    /// The score at `values` (a failed simulation scores as nothing within).
    pub fn evaluate(&self, values: &[f64]) -> Candidate {
        let mut v = Vec::new();
        let (score, rows) = match self.measure(values) {
            Ok(m) => {
                let (score, rows) = self.assess(&m, &mut v);
                (score, rows.iter().map(|t| t.weighted).collect())
            }
            Err(e) => {
                self.error.lock().expect("not poisoned").get_or_insert(e);
                let failed = Score {
                    torque_held: false,
                    within: 0,
                    trends: 0,
                    cost: f64::INFINITY,
                };
                (failed, vec![f64::NAN; self.paper.value_count()])
            }
        };
        Candidate {
            values: values.to_vec(),
            score,
            rows,
        }
    }

    pub(super) fn theta(&self, z: &[f64]) -> Vec<f64> {
        logistic(self.params, z)
    }

    pub(super) fn zeta(&self, values: &[f64]) -> Vec<f64> {
        logit(self.params, values)
    }

    /// Length of the objective vector: two entries per value row, and the trend margins (per
    /// mode-1 timing one for Fig. 19 and four for Fig. 18, one for the mode-2 torque range, one
    /// for the 4 N·m limit).
    pub(super) fn n_vector(&self) -> usize {
        2 * self.paper.value_count() + 5 * crate::experiments::TIMINGS.len() + 2
    }

    pub(super) fn fill(
        &self,
        m: Result<Measurements, String>,
        r: &mut [f64],
    ) -> Option<Measurements> {
        let mut v = Vec::with_capacity(r.len());
        match m {
            Ok(m) => {
                self.score(&m, &mut v);
                if v.len() == r.len() {
                    r.copy_from_slice(&v);
                    return Some(m);
                }
                r.iter_mut().for_each(|x| *x = MISSING);
                Some(m)
            }
            Err(e) => {
                self.error.lock().expect("not poisoned").get_or_insert(e);
                r.iter_mut().for_each(|x| *x = MISSING);
                None
            }
        }
    }
}

impl Problem for PaperObjective<'_> {
    fn n_params(&self) -> usize {
        self.params.len()
    }
    fn n_residuals(&self) -> usize {
        self.n_vector()
    }
    fn evaluate(&self, z: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        let base = self.fill(self.measure(&self.theta(z)), r);
        let (Some(jac), Some(base)) = (jac, base) else {
            return;
        };
        let n = self.params.len();
        let m = r.len();
        let columns: Vec<Vec<f64>> = (0..n)
            .into_par_iter()
            .map(|j| {
                let mut zp = z.to_vec();
                zp[j] += FD_STEP;
                let mut rp = vec![0.0; m];
                let mut meas = base.clone();
                let moved = self
                    .setup(&self.theta(&zp))
                    .and_then(|s| meas.update(&s, &self.groups[j], false).map(|_| meas));
                self.fill(moved, &mut rp);
                rp
            })
            .collect();
        for (j, rp) in columns.iter().enumerate() {
            for i in 0..m {
                jac[i * n + j] = (rp[i] - r[i]) / FD_STEP;
            }
        }
    }
}

impl ParamMap for PaperObjective<'_> {
    fn to_z(&self, values: &[f64]) -> Vec<f64> {
        self.zeta(values)
    }
    fn dtheta_dz(&self, z: &[f64], a: usize) -> f64 {
        logistic_slope(&self.params[a], z[a])
    }
}

/// Step of the forward differences in the transformed parameters.
pub(super) const FD_STEP: f64 = 1e-3;
