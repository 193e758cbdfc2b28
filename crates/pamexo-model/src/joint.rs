//! A rotational joint driven by muscle torques: Eq. (8) of the paper,
//! I theta'' + B_v theta' = tau, and with the human wrist, Eq. (11),
//! I theta'' + (B_v + B_j) theta' + k_j theta = tau.
//! Eq. (8) is Eq. (11) with B_j = k_j = 0.

/// Mechanical parameters of one degree of freedom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint {
    /// Mass moment of inertia I of the moving part (front part and hand), kg·m².
    pub inertia: f64,
    /// Viscous damping B_v of the device's bearings, N·m·s/rad.
    pub damping: f64,
    /// Viscous damping B_j of the human wrist, N·m·s/rad (0 for Eq. 8; 0.06 in the paper's Eq. 11).
    pub wrist_damping: f64,
    /// Stiffness k_j of the human wrist, N·m/rad (0 for Eq. 8; 3 in the paper's Eq. 11).
    pub wrist_stiffness: f64,
    /// Equivalent radius r of the joint, the moment arm of its muscles, m.
    pub radius: f64,
}

impl Joint {
    /// Eq. (11) solved for the angular acceleration theta'' (rad/s²) under the torque `torque`
    /// (N·m) at angle `angle` (rad) and rate `rate` (rad/s).
    #[inline]
    pub fn angular_acceleration(&self, torque: f64, angle: f64, rate: f64) -> f64 {
        (torque - (self.damping + self.wrist_damping) * rate - self.wrist_stiffness * angle)
            / self.inertia
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq11_at_a_hand_computed_point_and_eq8_as_its_special_case() {
        let j = Joint {
            inertia: 2e-3,
            damping: 0.1,
            wrist_damping: 0.06,
            wrist_stiffness: 3.0,
            radius: 0.06,
        };
        // (0.5 - 0.16·2 - 3·0.1) / 2e-3 = -60
        assert!((j.angular_acceleration(0.5, 0.1, 2.0) + 60.0).abs() < 1e-9);
        let eq8 = Joint {
            wrist_damping: 0.0,
            wrist_stiffness: 0.0,
            ..j
        };
        // (0.5 - 0.2) / 2e-3 = 150
        assert!((eq8.angular_acceleration(0.5, 0.1, 2.0) - 150.0).abs() < 1e-9);
    }
}
