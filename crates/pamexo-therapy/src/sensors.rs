//! What a plant's sensors give the supervisor each period: one [`Sensors`] sample with a
//! [`Stamp`] per value. Below both the plant (which fills it) and the supervisor (which checks
//! it), so neither imports the other.

use pamexo_model::{MAX_DOF, MAX_MUSCLES};

/// When one sensor value was sampled and whether its source vouches for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamp {
    /// Sample time, s, on the clock of [`Sensors::time`].
    pub time: f64,
    /// False when the source reports the value unusable (a wire break, an encoder error, a
    /// reading outside the converter's range).
    pub valid: bool,
}

impl Stamp {
    /// A valid value sampled at `time`.
    pub fn fresh(time: f64) -> Self {
        Stamp { time, valid: true }
    }
}

/// The stamps of every value of a [`Sensors`] sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamps {
    /// Angle (and rate) per DOF.
    pub angle: [Stamp; MAX_DOF],
    /// Pressure per muscle.
    pub pressure: [Stamp; MAX_MUSCLES],
    /// Supply line pressure.
    pub supply: Stamp,
}

impl Stamps {
    /// Every value valid and sampled at `time`.
    pub fn all(time: f64) -> Self {
        Stamps {
            angle: [Stamp::fresh(time); MAX_DOF],
            pressure: [Stamp::fresh(time); MAX_MUSCLES],
            supply: Stamp::fresh(time),
        }
    }
}

/// One sample of the sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensors {
    /// Plant time of the sample, s.
    pub time: f64,
    /// Angle per DOF, rad.
    pub angle: [f64; MAX_DOF],
    /// Sample counter of each angle sensor: it advances with every new reading.
    pub angle_seq: [u64; MAX_DOF],
    /// Angular rate per DOF, rad/s.
    pub rate: [f64; MAX_DOF],
    /// Muscle pressures, Pa abs.
    pub pressure: [f64; MAX_MUSCLES],
    /// Supply line pressure downstream of the shut-off valve, Pa abs.
    pub supply: f64,
    /// When each value was sampled, and its validity: the supervisor trips on an invalid value
    /// and on one older than its `max_sensor_age`.
    pub stamps: Stamps,
    /// When the valves commanded after the previous sample took effect, s on the plant's clock:
    /// between the two times (a terminal: the write sent and acknowledged). `None` where they
    /// took effect at the previous sample itself (a simulation holds still between its sample
    /// and the command).
    pub switched: Option<(f64, f64)>,
}

impl Sensors {
    /// When the values were sampled, s: the latest stamp of the first `dofs` angles and
    /// `muscles` pressures (a terminal samples a block at once; a simulation at [`Sensors::time`]).
    pub fn sampled(&self, dofs: usize, muscles: usize) -> f64 {
        let angles = self.stamps.angle[..dofs].iter();
        let pressures = self.stamps.pressure[..muscles].iter();
        angles
            .chain(pressures)
            .map(|s| s.time)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}
