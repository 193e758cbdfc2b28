//! The JSON views of therapy types that the pages read and send back: a profile in the form's
//! units and dotted keys.

use pamexo_therapy::Profile;
use serde_json::{json, Map, Value};

/// A profile in the form's units and keys (its passive wrist's keys only when it has one).
pub fn profile_json(p: &Profile) -> Value {
    let d = f64::to_degrees;
    let mut out = json!({
        "name": p.name,
        "description": p.description,
        "torque_limit_n_m": p.torque_limit,
        "max_pressure_bar_abs": p.max_pressure / 1e5,
        "max_speed_deg_per_s": d(p.max_speed),
        "safe_state": if p.safe_state == pamexo_model::ValveState::Block { "block" } else { "exhaust" },
        "fe.wrist_stiffness_n_m_per_rad": p.wrist[0].stiffness,
        "fe.wrist_damping_n_m_s_per_rad": p.wrist[0].damping,
        "ru.wrist_stiffness_n_m_per_rad": p.wrist[1].stiffness,
        "ru.wrist_damping_n_m_s_per_rad": p.wrist[1].damping,
        "range_deg.flexion": -d(p.range[0].0),
        "range_deg.extension": d(p.range[0].1),
        "range_deg.radial": -d(p.range[1].0),
        "range_deg.ulnar": d(p.range[1].1),
    });
    // the passive wrist's keys are its table's, flattened to the form's dotted names
    if let (Some(passive), Some(map)) = (&p.passive, out.as_object_mut()) {
        flatten("passive", &json!(passive.spec), map);
    }
    out
}

/// `value`'s leaves into `map` under dotted names below `prefix`.
fn flatten(prefix: &str, value: &Value, map: &mut Map<String, Value>) {
    match value {
        Value::Object(o) => {
            for (k, v) in o {
                flatten(&format!("{prefix}.{k}"), v, map);
            }
        }
        leaf => {
            map.insert(prefix.to_string(), leaf.clone());
        }
    }
}
