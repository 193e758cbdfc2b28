//! `[safety]`: the relief valves go into the model; the valves a supervisor commands (the supply
//! shut-off, the muscles' dump valves) are returned for whoever drives the plant.

use super::*;

/// The valves of `[safety]` that a supervisor commands (the relief valves act by themselves and
/// live in the model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyValves {
    /// Time from the supply shut-off command until the supply line is at atmosphere, s.
    pub shutoff_response: f64,
    /// Effective area of each muscle's dump valve, m² (0: none).
    pub muscle_dump_area: f64,
    /// Time from the dump command until the dump valves are open, s.
    pub muscle_dump_response: f64,
}

/// `[safety]`: the relief valves go into the model; the commanded valves are returned for
/// whoever drives the plant.
pub(super) fn safety(
    c: &Checker,
    s: &SafetySpec,
    model: Model,
    atmosphere_bar: f64,
) -> Result<(Model, SafetyValves), ScenarioError> {
    let ms = |key: &str, v: f64| {
        c.range(key, v, (0.0, true), (1000.0, true), "ms")
            .map(|x| x * 1e-3)
    };
    let valves = SafetyValves {
        shutoff_response: ms("safety.shutoff_response_ms", s.shutoff_response_ms)?,
        muscle_dump_area: c.range(
            "safety.muscle_dump_area_mm2",
            s.muscle_dump_area_mm2,
            (0.0, true),
            (100.0, true),
            "mm² (0: no dump valves)",
        )? * 1e-6,
        muscle_dump_response: ms("safety.muscle_dump_response_ms", s.muscle_dump_response_ms)?,
    };
    let Some(p) = s.relief_pressure_bar_abs else {
        return Ok((model, valves));
    };
    let relief = ReliefValve {
        cracking: c.range(
            "safety.relief_pressure_bar_abs",
            p,
            (atmosphere_bar, false),
            (100.0, true),
            "bar abs (above the atmosphere)",
        )? * BAR,
        full_lift: c.range(
            "safety.relief_full_lift_mbar",
            s.relief_full_lift_mbar,
            (0.0, false),
            (1000.0, true),
            "mbar",
        )? * 100.0,
        area: c.range(
            "safety.relief_area_mm2",
            s.relief_area_mm2,
            (0.0, false),
            (100.0, true),
            "mm²",
        )? * 1e-6,
    };
    let model = model
        .with_relief(Some(relief))
        .map_err(|e| c.err("safety", "-", e.to_string()))?;
    Ok((model, valves))
}
