//! Where a key is in a scenario's text: the line a refusal names (`locate`), and the parse error of a
//! file that is not a scenario, blamed on its key.

use super::*;

/// The error of a scenario text that does not parse (`first`): the key's path (from a second,
/// tracked parse, which fails the same way) at its line.
pub(super) fn parse_error(text: &str, origin: &str, first: toml::de::Error) -> ScenarioError {
    let deserializer = toml::Deserializer::new(text);
    let e = match serde_path_to_error::deserialize::<_, ScenarioSpec>(deserializer) {
        Err(e) => e,
        Ok(_) => return ScenarioError::parse(origin, String::new(), first.to_string().trim()),
    };
    let key = e.path().to_string();
    let message = e.into_inner().to_string().trim().to_string();
    // a schedule error names its key inside the table: report the full key at its line
    if let Some((inner, rest)) = message
        .split_once(crate::spec::SCHEDULE_KEY_PREFIX)
        .and_then(|(_, r)| r.split_once("`: "))
    {
        let key = format!("schedule.{inner}");
        let origin = match locate(text, &key) {
            Some(line) => format!("{origin}:{line}"),
            None => origin.to_string(),
        };
        return ScenarioError::Parse {
            origin,
            key,
            message: rest.trim().to_string(),
        };
    }
    ScenarioError::parse(origin, key, &message)
}

/// The 1-based line of a dotted key path such as `joints.fe.inertia_kg_m2` or
/// `schedule.entries[2].time_s` in a TOML text, or of its closest parent that can be found.
pub fn locate(text: &str, key: &str) -> Option<usize> {
    let mut parts: Vec<&str> = key.split('.').collect();
    while !parts.is_empty() {
        if let Some(line) = locate_exact(text, &parts) {
            return Some(line);
        }
        parts.pop();
    }
    None
}

pub(super) fn locate_exact(text: &str, parts: &[&str]) -> Option<usize> {
    // split a trailing array index off the table part: entries[2]
    let (table_parts, leaf) = parts.split_at(parts.len() - 1);
    let leaf = leaf[0];
    let mut table = String::new();
    let mut nth = 0usize;
    for (i, p) in table_parts.iter().enumerate() {
        if i > 0 {
            table.push('.');
        }
        match p.split_once('[') {
            Some((name, idx)) => {
                table.push_str(name);
                nth = idx.trim_end_matches(']').parse().ok()?;
            }
            None => table.push_str(p),
        }
    }
    let leaf_name = leaf.split('[').next()?;
    let mut in_table = table.is_empty();
    let mut seen = 0usize;
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with('[') {
            let name = line.trim_start_matches('[').split(']').next()?.trim();
            if line.starts_with("[[") && name == table {
                in_table = seen == nth;
                seen += 1;
            } else {
                in_table = name == table;
            }
            // the leaf itself may be a table header
            let full = if table.is_empty() {
                leaf_name.to_string()
            } else {
                format!("{table}.{leaf_name}")
            };
            if name == full {
                return Some(n + 1);
            }
            continue;
        }
        if in_table {
            if let Some((k, _)) = line.split_once('=') {
                if k.trim() == leaf_name {
                    return Some(n + 1);
                }
            }
        }
    }
    None
}
