//! The pneumatic circuit of one muscle: a 5/3 directional control valve (DCV) and a one-way flow
//! control valve (paper Sect. 2.3, Fig. 6; Sect. 3.1).
//!
//! The DCV only routes the air; its dynamics are neglected as in the paper (Sect. 3.1, refs. 31-32).
//! The flow control valve is an adjustable orifice (Eqs. 1-2). "One-way" valves throttle one
//! direction and pass the other through a check valve, so the charging and the discharging
//! paths carry separate conductances.

use crate::orifice::FlowLaw;

/// State of a 5/3 directional control valve, as seen by its muscle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ValveState {
    /// Supply connected to the muscle through the charging conductance.
    Charge,
    /// Centre position: the muscle port is closed, no flow.
    #[default]
    Block,
    /// Muscle connected to atmosphere through the discharging conductance.
    Exhaust,
}

impl ValveState {
    /// Numeric code written in traces: +1 charge, 0 block, -1 exhaust.
    pub fn code(self) -> i8 {
        match self {
            ValveState::Charge => 1,
            ValveState::Block => 0,
            ValveState::Exhaust => -1,
        }
    }

    /// Lower-case name used in scenario files and reports.
    pub fn name(self) -> &'static str {
        match self {
            ValveState::Charge => "charge",
            ValveState::Block => "block",
            ValveState::Exhaust => "exhaust",
        }
    }
}

/// The flow control valve of one muscle: one restriction for each direction of the DCV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowControlValve {
    /// Law of the path supply -> muscle, used while the DCV is in [`ValveState::Charge`].
    pub charge: FlowLaw,
    /// Law of the path muscle -> atmosphere, used while the DCV is in [`ValveState::Exhaust`].
    pub discharge: FlowLaw,
}
