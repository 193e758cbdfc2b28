//! The wrist's passive elastic moment as a function of both angles: a realistic patient beyond
//! Eq. (11)'s linear spring (`docs/model.md`, "The passive wrist").
//!
//! With θ_f the flexion/extension angle and θ_r the radial/ulnar angle (rad, the signs of
//! `docs/model.md`: flexion and radial deviation negative), the moment on DOF k (N·m) is
//!
//! M_k = −( k_{k,s} θ_k + k_c θ_other + sgn(θ_k) A_{k,s} (e^u − 1 − u) ),
//! u = (|θ_k| − θ_on,{k,s}) / θ_s,{k,s} where |θ_k| > θ_on (else the last term is 0),
//!
//! where s is the side of DOF k that θ_k lies on (flexion or extension; radial or ulnar):
//! - k_{k,s} (N·m/rad) is the slope near neutral on that side and k_c (N·m/rad) the coupling:
//!   together a 2 × 2 stiffness matrix per quadrant, anisotropic and rotated as Formica et al.
//!   (J. Neurophysiol. 108:1158, 2012) measured;
//! - the last term stiffens the wrist exponentially beyond the onset θ_on (rad) with the angle
//!   scale θ_s (rad); its amplitude A (N·m) is fitted so that the moment at one published angle
//!   equals the published moment ([`EndRange::fit`], e.g. Delp, Grierson and Buchanan 1996).
//!
//! The moment is minus the gradient of the potential
//! V = Σ_k [½ k_{k,s} θ_k² + A θ_s² (e^u − 1 − u − u²/2)] + k_c θ_f θ_r, so the patient stores
//! and returns energy and never adds any. The moment is continuous with its first derivative
//! (the stiffness) in each angle, except for the jump of slope at neutral that the side-dependent
//! slopes k_{k,s} are. Damping stays Eq. (11)'s B_j of each joint.

use crate::error::ModelError;

/// Exponential end-range stiffening on one side of one DOF.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EndRange {
    /// θ_on: where the stiffening begins, rad (≥ 0, a magnitude).
    pub onset: f64,
    /// θ_s: the angle over which the stiffening grows by e, rad (> 0).
    pub scale: f64,
    /// A: the amplitude, N·m (0: no end-range stiffening).
    pub amplitude: f64,
}

impl EndRange {
    /// The end-range moment magnitude (N·m) at angle magnitude `angle` (rad).
    #[inline]
    pub fn moment(&self, angle: f64) -> f64 {
        if self.amplitude == 0.0 || angle <= self.onset {
            return 0.0;
        }
        let u = (angle - self.onset) / self.scale;
        self.amplitude * (u.exp_m1() - u)
    }

    /// Its stiffness d moment / d angle at angle magnitude `angle`, N·m/rad.
    pub fn stiffness(&self, angle: f64) -> f64 {
        if self.amplitude == 0.0 || angle <= self.onset {
            return 0.0;
        }
        let u = (angle - self.onset) / self.scale;
        self.amplitude * u.exp_m1() / self.scale
    }

    /// The end range whose total moment with a neutral slope `slope` (N·m/rad) is `moment`
    /// (N·m) at the angle magnitude `angle` (rad), with onset and scale as given (rad): solves
    /// `slope · angle + A (e^u − 1 − u) = moment` for A. Errors say what is wrong, in words.
    pub fn fit(
        slope: f64,
        onset: f64,
        scale: f64,
        angle: f64,
        moment: f64,
    ) -> Result<EndRange, String> {
        if moment == 0.0 {
            return Ok(EndRange {
                onset,
                scale,
                amplitude: 0.0,
            });
        }
        if angle <= onset {
            return Err(format!(
                "the published angle ({:.2} degrees) must lie beyond the onset ({:.2} degrees)",
                angle.to_degrees(),
                onset.to_degrees()
            ));
        }
        let linear = slope * angle;
        if linear >= moment {
            return Err(format!(
                "the slope alone gives {linear:.4} N·m at {:.2} degrees, not less than the published {moment} N·m",
                angle.to_degrees()
            ));
        }
        let u = (angle - onset) / scale;
        let shape = u.exp_m1() - u;
        let amplitude = (moment - linear) / shape;
        if !(amplitude.is_finite() && amplitude > 0.0) {
            return Err(format!(
                "no finite amplitude fits: e^u - 1 - u = {shape:e} at u = {u:.3}"
            ));
        }
        Ok(EndRange {
            onset,
            scale,
            amplitude,
        })
    }
}

/// One side of one DOF: the slope near neutral and the end range.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Side {
    /// k_{k,s}: the slope near neutral on this side, N·m/rad (≥ 0).
    pub slope: f64,
    /// The end-range stiffening on this side.
    pub end: EndRange,
}

/// The passive wrist of the module docs. Index 0 of a DOF's sides is its negative side
/// (flexion, radial deviation), index 1 its positive side (extension, ulnar deviation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PassiveWrist {
    /// `[fe: [flexion, extension], ru: [radial, ulnar]]`.
    pub sides: [[Side; 2]; 2],
    /// k_c: the off-diagonal stiffness, N·m/rad (its sign turns the stiffness ellipse).
    pub coupling: f64,
}

impl PassiveWrist {
    /// The side of DOF `dof` that `angle` lies on.
    #[inline]
    fn side(&self, dof: usize, angle: f64) -> &Side {
        &self.sides[dof][usize::from(angle > 0.0)]
    }

    /// The passive moment `[M_fe, M_ru]` (N·m) at angles `fe`, `ru` (rad), module docs.
    #[inline]
    pub fn moment(&self, fe: f64, ru: f64) -> [f64; 2] {
        let one = |dof: usize, own: f64, other: f64| {
            let s = self.side(dof, own);
            -(s.slope * own + self.coupling * other + own.signum() * s.end.moment(own.abs()))
        };
        [one(0, fe, ru), one(1, ru, fe)]
    }

    /// The stiffness matrix −∂M/∂θ at angles `fe`, `ru` (rad), N·m/rad.
    pub fn stiffness(&self, fe: f64, ru: f64) -> [[f64; 2]; 2] {
        let diag = |dof: usize, a: f64| {
            let s = self.side(dof, a);
            s.slope + s.end.stiffness(a.abs())
        };
        [[diag(0, fe), self.coupling], [self.coupling, diag(1, ru)]]
    }

    /// The least stiffness of the neutral slopes over the four quadrants: the smallest
    /// eigenvalue of any quadrant's `[[k_f, k_c], [k_c, k_r]]`, N·m/rad. The end ranges only
    /// add stiffness, so V ≥ ½ λ |θ|² everywhere with this λ: a constant torque T moves the
    /// wrist from rest at neutral at most 2 |T| / λ.
    pub fn least_stiffness(&self) -> f64 {
        let mut least = f64::INFINITY;
        for f in &self.sides[0] {
            for r in &self.sides[1] {
                let k = [[f.slope, self.coupling], [self.coupling, r.slope]];
                least = least.min(principal(k).0);
            }
        }
        least
    }

    /// Checks every parameter (SI): finite non-negative slopes and amplitudes, positive scales,
    /// and a stiffness matrix that is positive semi-definite in every quadrant (k_c² ≤ k_f k_r).
    pub fn check(&self) -> Result<(), ModelError> {
        const NAMES: [[&str; 2]; 2] = [["flexion", "extension"], ["radial", "ulnar"]];
        for (dof, sides) in self.sides.iter().enumerate() {
            for (i, s) in sides.iter().enumerate() {
                let p = |f: &str| format!("passive.{}.{f}", NAMES[dof][i]);
                crate::error::non_negative(&p("slope"), s.slope)?;
                crate::error::non_negative(&p("end.onset"), s.end.onset)?;
                crate::error::positive(&p("end.scale"), s.end.scale)?;
                crate::error::non_negative(&p("end.amplitude"), s.end.amplitude)?;
            }
        }
        if !self.coupling.is_finite() || self.least_stiffness() < -1e-12 {
            return Err(ModelError::range(
                "passive.coupling",
                self.coupling,
                "must be finite with k_c² ≤ k_f k_r for the slopes of every quadrant (a passive wrist stores energy; it cannot release more than it took)",
            ));
        }
        Ok(())
    }
}

/// The principal stiffnesses (least, largest; N·m/rad) of a symmetric 2 × 2 stiffness `k`, and
/// the angle of its least stiff axis from the flexion/extension axis towards +radial/ulnar,
/// degrees in (−90, 90].
pub fn principal(k: [[f64; 2]; 2]) -> (f64, f64, f64) {
    let (a, b, c) = (k[0][0], k[1][1], k[0][1]);
    let mean = 0.5 * (a + b);
    let half = (0.25 * (a - b) * (a - b) + c * c).sqrt();
    // the largest axis is at φ with tan 2φ = 2c / (a − b); the least is a right angle from it
    let mut axis = (0.5 * (2.0 * c).atan2(a - b) + std::f64::consts::FRAC_PI_2).to_degrees();
    if axis > 90.0 {
        axis -= 180.0;
    }
    (mean - half, mean + half, axis)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wrist() -> PassiveWrist {
        let side = |slope, onset_deg: f64, angle_deg: f64, moment| Side {
            slope,
            end: EndRange::fit(
                slope,
                onset_deg.to_radians(),
                15f64.to_radians(),
                angle_deg.to_radians(),
                moment,
            )
            .unwrap(),
        };
        PassiveWrist {
            sides: [
                [side(0.15, 40.0, 90.0, 0.5), side(0.25, 40.0, 90.0, 1.2)],
                [side(0.5, 10.0, 25.0, 0.9), side(0.45, 15.0, 35.0, 0.9)],
            ],
            coupling: 0.12,
        }
    }

    #[test]
    fn the_fit_meets_the_published_moment_and_the_centre_stays_soft() {
        let w = wrist();
        // extension (+fe) at 90 degrees: the wrist pushes back with 1.2 N m
        let m = w.moment(90f64.to_radians(), 0.0);
        assert!((m[0] + 1.2).abs() < 1e-12, "{m:?}");
        let m = w.moment(-90f64.to_radians(), 0.0);
        assert!((m[0] - 0.5).abs() < 1e-12, "{m:?}");
        let m = w.moment(0.0, 35f64.to_radians());
        assert!((m[1] + 0.9).abs() < 1e-12, "{m:?}");
        // the coupling acts on the other DOF: ulnar deviation pulls flexion/extension by -k_c θ_r
        assert!((m[0] + 0.12 * 35f64.to_radians()).abs() < 1e-12);
        // central range: the slope alone, 0.15 N m/rad x 30 degrees
        let m = w.moment(-30f64.to_radians(), 0.0);
        assert!((m[0] - 0.15 * 30f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn the_moment_is_the_negative_gradient_of_a_potential() {
        // the curl of M vanishes and the stiffness is -dM/dθ: central differences at points in
        // all four quadrants, inside and beyond the onsets
        let w = wrist();
        let h = 1e-6;
        for (f, r) in [(0.3, 0.1), (-1.2, 0.5), (1.4, -0.3), (-0.2, -0.4)] {
            let k = w.stiffness(f, r);
            let d_f = |g: f64| w.moment(f + g, r);
            let d_r = |g: f64| w.moment(f, r + g);
            let kff = -(d_f(h)[0] - d_f(-h)[0]) / (2.0 * h);
            let krf = -(d_f(h)[1] - d_f(-h)[1]) / (2.0 * h);
            let kfr = -(d_r(h)[0] - d_r(-h)[0]) / (2.0 * h);
            let krr = -(d_r(h)[1] - d_r(-h)[1]) / (2.0 * h);
            assert!(
                (kff - k[0][0]).abs() < 1e-5 * (1.0 + k[0][0]),
                "{kff} {k:?}"
            );
            assert!(
                (krr - k[1][1]).abs() < 1e-5 * (1.0 + k[1][1]),
                "{krr} {k:?}"
            );
            assert!((kfr - krf).abs() < 1e-6, "curl {kfr} {krf}");
            assert!((kfr - w.coupling).abs() < 1e-6);
        }
    }

    #[test]
    fn fits_and_checks_refuse_what_cannot_be() {
        // the slope alone already exceeds the published moment
        let e = EndRange::fit(1.0, 0.5, 0.2, 1.5, 1.0).unwrap_err();
        assert!(e.contains("slope alone"), "{e}");
        let e = EndRange::fit(0.1, 1.0, 0.2, 0.9, 1.0).unwrap_err();
        assert!(e.contains("beyond the onset"), "{e}");
        let mut w = wrist();
        w.coupling = 0.5; // 0.25 > 0.15 x 0.45
        assert!(w.least_stiffness() < 0.0);
        assert!(w
            .check()
            .unwrap_err()
            .to_string()
            .contains("passive.coupling"));
        w.coupling = 0.1;
        w.sides[1][0].end.scale = 0.0;
        assert!(w
            .check()
            .unwrap_err()
            .to_string()
            .contains("radial.end.scale"));
    }
}
