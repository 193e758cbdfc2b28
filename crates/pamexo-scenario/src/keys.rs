//! One typed way to read and set any scenario key by its dotted path
//! (`joints.fe.inertia_kg_m2`, `initial.angles_deg.fe`, `schedule.entries[2].time_s`).
//!
//! - On a [`ScenarioSpec`] ([`get`], [`set`]): the spec (for a set, only the sections the keys
//!   name) is serialised to a TOML value, the key is read or replaced there and the result
//!   deserialised again, so every key of the format, defaults included, is reachable, and a
//!   wrong key or type is refused by the same checks as a file (unknown keys, types), with the
//!   key path in the message.
//! - On a scenario *text* ([`set_value`], [`set_raw`]): the text is parsed as a TOML document
//!   (`toml_edit`) and the value replaced in it, keeping every comment and the layout; the
//!   value's own comment is kept or replaced.

use crate::spec::ScenarioSpec;
use toml::Value;

/// One step of a key path: a table key or an array index.
#[derive(Debug, Clone, PartialEq)]
enum Step<'a> {
    Key(&'a str),
    Index(usize),
}

/// Splits `a.b[2].c` into steps.
fn steps(key: &str) -> Result<Vec<Step<'_>>, String> {
    let mut out = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() {
            return Err(format!("key {key:?}: empty name in the path"));
        }
        out.push(Step::Key(name));
        while let Some(r) = rest.strip_prefix('[') {
            let close = r
                .find(']')
                .ok_or_else(|| format!("key {key:?}: unclosed '['"))?;
            let index = r[..close]
                .parse::<usize>()
                .map_err(|_| format!("key {key:?}: {:?} is not an index", &r[..close]))?;
            out.push(Step::Index(index));
            rest = &r[close + 1..];
        }
        if !rest.is_empty() {
            return Err(format!("key {key:?}: unexpected {rest:?} after an index"));
        }
    }
    Ok(out)
}

/// The value of `key` in `spec` (defaults included), or an error naming the key.
pub fn get(spec: &ScenarioSpec, key: &str) -> Result<Value, String> {
    // only the key's section is written out, where it is one that is always there
    let section = key
        .split_once('.')
        .and_then(|(s, _)| Some((s, section_value(spec, s)?)));
    let root = match section {
        Some((s, value)) => Value::Table(toml::map::Map::from_iter([(s.to_string(), value?)])),
        None => to_toml(spec)?,
    };
    let mut node = &root;
    for step in steps(key)? {
        node = match (step, node) {
            (Step::Key(k), Value::Table(t)) => t.get(k),
            (Step::Index(i), Value::Array(a)) => a.get(i),
            _ => None,
        }
        .ok_or_else(|| format!("key {key}: no such key in the scenario"))?;
    }
    Ok(node.clone())
}

/// The numeric value of `key` (integers are widened), or an error naming the key.
pub fn get_f64(spec: &ScenarioSpec, key: &str) -> Result<f64, String> {
    match get(spec, key)? {
        Value::Float(v) => Ok(v),
        Value::Integer(v) => Ok(v as f64),
        other => Err(format!(
            "key {key}: holds {} {other}, expected a number",
            other.type_str()
        )),
    }
}

/// `spec` with `key` set to `value`. A key that the format does not have, or a value of the
/// wrong type, is refused with the key path. Ranges are checked when the spec is compiled.
pub fn set(spec: &ScenarioSpec, key: &str, value: Value) -> Result<ScenarioSpec, String> {
    set_many(spec, &[(key, value)])
}

/// `spec` with every `(key, value)` of `pairs` set, checked together (as [`set`] for each).
/// Only the sections the keys name go through a TOML value and back (each alone, with all its
/// keys); the rest of the spec is cloned as it is. A key of a section the spec leaves out
/// (`reproduction`), or a bare section name, takes the whole spec's round trip.
pub fn set_many(spec: &ScenarioSpec, pairs: &[(&str, Value)]) -> Result<ScenarioSpec, String> {
    let mut out = spec.clone();
    let mut done: Vec<&str> = Vec::new();
    for (key, _) in pairs {
        let section = key.split_once('.').map_or(*key, |(s, _)| s);
        if done.contains(&section) {
            continue;
        }
        done.push(section);
        let these: Vec<(&str, &Value)> = pairs
            .iter()
            .filter(|(k, _)| k.strip_prefix(section).is_some_and(|r| r.starts_with('.')))
            .map(|(k, v)| (*k, v))
            .collect();
        let set = if these.is_empty() {
            None
        } else {
            set_section(&mut out, spec, section, &these)
        };
        match set {
            Some(result) => result?,
            None => return set_whole(spec, pairs),
        }
    }
    Ok(out)
}

/// The sections a key path can start with, each reachable alone: the spec's fields that are
/// always present (`reproduction` is optional and goes through the whole spec).
macro_rules! sections {
    ($($field:ident),*) => {
        /// Section `name` of `spec` as a TOML value, or None for a name that is not one.
        fn section_value(spec: &ScenarioSpec, name: &str) -> Option<Result<Value, String>> {
            match name {
                $(stringify!($field) => Some(to_toml(&spec.$field)),)*
                _ => None,
            }
        }

        /// Section `name` of `out` replaced by that of `spec` with `pairs` set, or None for a
        /// name that is not one.
        fn set_section(
            out: &mut ScenarioSpec,
            spec: &ScenarioSpec,
            name: &str,
            pairs: &[(&str, &Value)],
        ) -> Option<Result<(), String>> {
            match name {
                $(stringify!($field) => {
                    Some(round_trip(&spec.$field, name, pairs).map(|v| out.$field = v))
                })*
                _ => None,
            }
        }
    };
}

sections!(
    scenario,
    environment,
    chamber,
    plant,
    joints,
    muscle,
    valves,
    initial,
    schedule,
    simulation,
    solver,
    safety,
    passive
);

fn to_toml<T: serde::Serialize>(part: &T) -> Result<Value, String> {
    Value::try_from(part).map_err(|e| format!("the scenario cannot be written as TOML: {e}"))
}

/// One section of the spec with `pairs` (full key paths inside `section`) set, through a TOML
/// value. The section goes back under its own name (a one-entry table), so errors name the full
/// key and the path inside the spec exactly as [`set_whole`]'s do.
fn round_trip<T: serde::Serialize + serde::de::DeserializeOwned>(
    part: &T,
    section: &str,
    pairs: &[(&str, &Value)],
) -> Result<T, String> {
    let mut root = Value::Table(toml::map::Map::from_iter([(
        section.to_string(),
        to_toml(part)?,
    )]));
    for (key, value) in pairs {
        insert(&mut root, key, (*value).clone())?;
    }
    let mut back: std::collections::BTreeMap<String, T> = from_value(root, pairs[0].0)?;
    back.remove(section)
        .ok_or_else(|| format!("key {}: the section {section} went missing", pairs[0].0))
}

/// `pairs` set through the whole spec's TOML value.
fn set_whole(spec: &ScenarioSpec, pairs: &[(&str, Value)]) -> Result<ScenarioSpec, String> {
    let mut root = to_toml(spec)?;
    for (key, value) in pairs {
        insert(&mut root, key, value.clone())?;
    }
    from_value(root, pairs.first().map_or("", |p| p.0))
}

/// `v` as an integer when it is a whole number that a float holds exactly (|v| ≤ 2⁵³).
pub fn whole(v: f64) -> Option<i64> {
    const EXACT: f64 = 9_007_199_254_740_992.0; // 2^53
    (v.fract() == 0.0 && v.abs() <= EXACT).then_some(v as i64)
}

/// A whole number given as a float (a sweep's values, a NumPy float) where the format holds an
/// integer (`solver.max_steps`) is that integer; any other value is left as it is, so a
/// fraction is still refused as "expected an integer".
fn keep_integer(existing: Option<&Value>, value: Value) -> Value {
    match (existing, &value) {
        (Some(Value::Integer(_)), Value::Float(v)) => whole(*v).map_or(value, Value::Integer),
        _ => value,
    }
}

fn insert(root: &mut Value, key: &str, value: Value) -> Result<(), String> {
    let path = steps(key)?;
    let (last, parents) = path.split_last().expect("a path has at least one step");
    let mut node = root;
    for step in parents {
        node = match (step, node) {
            (Step::Key(k), Value::Table(t)) => t
                .entry(k.to_string())
                .or_insert_with(|| Value::Table(Default::default())),
            (Step::Index(i), Value::Array(a)) => a
                .get_mut(*i)
                .ok_or_else(|| format!("key {key}: index {i} is out of range"))?,
            _ => return Err(format!("key {key}: no such key in the scenario")),
        };
    }
    match (last, node) {
        (Step::Key(k), Value::Table(t)) => {
            let value = keep_integer(t.get(*k), value);
            t.insert(k.to_string(), value);
        }
        (Step::Index(i), Value::Array(a)) if *i < a.len() => {
            a[*i] = keep_integer(Some(&a[*i]), value);
        }
        _ => return Err(format!("key {key}: no such key in the scenario")),
    }
    Ok(())
}

/// `root` read back as `T` (the whole spec, or a section under its name); errors name `key`
/// and the path inside the spec.
fn from_value<T: serde::de::DeserializeOwned>(root: Value, key: &str) -> Result<T, String> {
    serde_path_to_error::deserialize(root).map_err(|e| {
        format!(
            "key {key}: {} (at {})",
            e.inner().to_string().trim(),
            e.path()
        )
    })
}

/// `spec` with every `(key, number)` of `pairs` set, in one pass (as [`set`] for each).
pub fn set_many_f64(spec: &ScenarioSpec, pairs: &[(&str, f64)]) -> Result<ScenarioSpec, String> {
    let pairs: Vec<(&str, Value)> = pairs.iter().map(|(k, v)| (*k, Value::Float(*v))).collect();
    set_many(spec, &pairs)
}

/// `spec` with the number `value` at `key`.
pub fn set_f64(spec: &ScenarioSpec, key: &str, value: f64) -> Result<ScenarioSpec, String> {
    set(spec, key, Value::Float(value))
}

/// Replaces the value of `key` in a scenario text with the number `value`, keeping every
/// comment; `comment` replaces the value's own comment when given.
pub fn set_value(
    text: &str,
    key: &str,
    value: f64,
    comment: Option<&str>,
) -> Result<String, String> {
    set_item(text, key, toml_edit::Value::from(value), comment)
}

/// Like [`set_value`] with the value given as a TOML literal (`3`, `"fe"`, `["fe_ext"]`).
pub fn set_raw(
    text: &str,
    key: &str,
    literal: &str,
    comment: Option<&str>,
) -> Result<String, String> {
    let value: toml_edit::Value = literal
        .parse()
        .map_err(|e| format!("key {key}: {literal:?} is not a TOML value: {e}"))?;
    set_item(text, key, value, comment)
}

/// Column at which a value's comment starts in the shipped files.
const COMMENT_COLUMN: usize = 42;

fn set_item(
    text: &str,
    key: &str,
    value: toml_edit::Value,
    comment: Option<&str>,
) -> Result<String, String> {
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e| format!("the scenario text is not valid TOML: {e}"))?;
    let inserted = set_in_document(&mut doc, key, value, comment)?;
    let out = doc.to_string();
    if inserted {
        let checked: Result<crate::spec::ScenarioSpec, _> =
            serde_path_to_error::deserialize(toml::Deserializer::new(&out));
        if let Err(e) = checked {
            let message = e.inner().message().trim().to_string();
            return Err(if message.starts_with("unknown field") {
                format!("key {key}: no such key in the scenario format (docs/scenario.md lists every key)")
            } else {
                format!("key {key}: {message}")
            });
        }
    }
    Ok(out)
}

/// Replaces (or adds, in its table) the value of `key` in a parsed scenario document, keeping
/// every comment; `comment` replaces the value's own comment when given. Returns whether the key
/// was added: the caller then checks that the format knows it (as [`set_raw`] does, or by
/// setting the same key in the spec with [`set`]).
pub fn set_in_document(
    doc: &mut toml_edit::DocumentMut,
    key: &str,
    mut value: toml_edit::Value,
    comment: Option<&str>,
) -> Result<bool, String> {
    let path = steps(key)?;
    // a comment can only follow a value on its own line, not one inside an inline table or array
    let own_line = own_line(doc.as_table(), &path);
    let comment = comment.filter(|_| own_line);
    let inserted = leaf(doc.as_table_mut(), &path).is_none();
    if inserted {
        // a key the text leaves at its default: add it to its (existing) table, if the
        // scenario schema knows it (checked below)
        let (Some(Step::Key(last)), Some(parent)) = (path.last(), path.split_last().map(|p| p.1))
        else {
            return Err(format!("key {key} not found"));
        };
        if table_at(doc.as_table_mut(), parent).is_none() {
            // a table the text leaves out entirely: add it (the schema check below decides)
            create_tables(doc.as_table_mut(), parent);
        }
        let table = table_at(doc.as_table_mut(), parent)
            .ok_or_else(|| format!("key {key} not found (no table for it)"))?;
        table.insert(last, toml_edit::Item::Value(toml_edit::Value::from(false)));
    }
    let old = leaf(doc.as_table_mut(), &path).ok_or_else(|| format!("key {key} not found"))?;
    let width = match path.last() {
        Some(Step::Key(k)) => k.len() + 3 + value.to_string().trim().len(),
        _ => 0,
    };
    let prefix = old.decor().prefix().and_then(|p| p.as_str()).unwrap_or(" ");
    let suffix = match comment {
        Some(c) => format!(
            "{}# {c}",
            " ".repeat(COMMENT_COLUMN.saturating_sub(width).max(1))
        ),
        None => old
            .decor()
            .suffix()
            .and_then(|s| s.as_str())
            .unwrap_or("")
            .to_string(),
    };
    value.decor_mut().set_prefix(prefix.to_string());
    value.decor_mut().set_suffix(suffix);
    *old = value;
    Ok(inserted)
}

/// A `toml_edit` value (a literal parsed with its layout) as a plain TOML value, for [`set`].
pub fn plain(value: &toml_edit::Value) -> Value {
    match value {
        toml_edit::Value::String(s) => Value::String(s.value().clone()),
        toml_edit::Value::Integer(i) => Value::Integer(*i.value()),
        toml_edit::Value::Float(f) => Value::Float(*f.value()),
        toml_edit::Value::Boolean(b) => Value::Boolean(*b.value()),
        toml_edit::Value::Datetime(d) => Value::Datetime(*d.value()),
        toml_edit::Value::Array(a) => Value::Array(a.iter().map(plain).collect()),
        toml_edit::Value::InlineTable(t) => {
            Value::Table(t.iter().map(|(k, v)| (k.to_string(), plain(v))).collect())
        }
    }
}

/// Whether the value at `path` is written as its own `key = value` line (its parents are all
/// standard tables).
fn own_line(table: &toml_edit::Table, path: &[Step]) -> bool {
    match path {
        [Step::Key(_)] => true,
        [Step::Key(k), rest @ ..] => match table.get(k) {
            Some(toml_edit::Item::Table(t)) => own_line(t, rest),
            _ => false,
        },
        _ => false,
    }
}

/// Adds the standard tables of `path` (table keys only) that `table` lacks.
fn create_tables(table: &mut dyn toml_edit::TableLike, path: &[Step]) {
    let Some((Step::Key(k), rest)) = path.split_first() else {
        return;
    };
    let item = table
        .entry(k)
        .or_insert(toml_edit::Item::Table(toml_edit::Table::new()));
    if let Some(t) = item.as_table_like_mut() {
        create_tables(t, rest);
    }
}

/// The table (standard or inline) at `path` under `table`, through tables and arrays of tables.
fn table_at<'a>(
    table: &'a mut dyn toml_edit::TableLike,
    path: &[Step],
) -> Option<&'a mut dyn toml_edit::TableLike> {
    let Some((Step::Key(k), rest)) = path.split_first() else {
        return path.is_empty().then_some(table);
    };
    let item = table.get_mut(k)?;
    match (rest.first(), item) {
        (Some(Step::Index(i)), toml_edit::Item::ArrayOfTables(a)) => {
            table_at(a.get_mut(*i)?, &rest[1..])
        }
        (_, item) => table_at(item.as_table_like_mut()?, rest),
    }
}

/// The value at `path` under `table`, through tables, inline tables and arrays.
fn leaf<'a>(
    table: &'a mut dyn toml_edit::TableLike,
    path: &[Step],
) -> Option<&'a mut toml_edit::Value> {
    let (Step::Key(k), rest) = path.split_first()? else {
        return None;
    };
    let item = table.get_mut(k)?;
    match (rest.first(), item) {
        (None, toml_edit::Item::Value(v)) => Some(v),
        (Some(Step::Index(i)), toml_edit::Item::ArrayOfTables(a)) => {
            leaf(a.get_mut(*i)?, &rest[1..])
        }
        (Some(Step::Index(i)), toml_edit::Item::Value(toml_edit::Value::Array(a))) => {
            value_leaf(a.get_mut(*i)?, &rest[1..])
        }
        (Some(Step::Key(_)), item) => leaf(item.as_table_like_mut()?, rest),
        _ => None,
    }
}

fn value_leaf<'a>(
    value: &'a mut toml_edit::Value,
    path: &[Step],
) -> Option<&'a mut toml_edit::Value> {
    match value {
        _ if path.is_empty() => Some(value),
        toml_edit::Value::InlineTable(t) => leaf(t, path),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> ScenarioSpec {
        crate::parse(crate::presets::base(), "base").unwrap().spec
    }

    #[test]
    fn get_reads_written_and_default_keys() {
        let s = base();
        assert_eq!(get_f64(&s, "joints.fe.radius_m").unwrap(), 0.06);
        // not written in the preset: its default
        assert_eq!(get_f64(&s, "solver.max_steps").unwrap(), 1_000_000.0);
        assert!(get(&s, "joints.fe.nothing")
            .unwrap_err()
            .contains("joints.fe.nothing"));
    }

    #[test]
    fn set_changes_one_key_and_refuses_unknown_ones() {
        let s = base();
        let t = set_f64(&s, "joints.ru.inertia_kg_m2", 4.5e-3).unwrap();
        assert_eq!(t.joints["ru"].inertia_kg_m2, 4.5e-3);
        assert_eq!(t.joints["fe"].inertia_kg_m2, s.joints["fe"].inertia_kg_m2);
        let e = set_f64(&s, "muscle.colour", 1.0).unwrap_err();
        assert!(
            e.contains("muscle.colour") && e.contains("unknown field"),
            "{e}"
        );
        let e = set(&s, "muscle.force_law", Value::Float(1.0)).unwrap_err();
        assert!(e.contains("muscle.force_law"), "{e}");
        let t = set_f64(&s, "initial.angles_deg.fe", 3.0).unwrap();
        assert_eq!(t.initial.angles_deg["fe"], 3.0);
    }

    #[test]
    fn a_whole_float_sets_an_integer_key_and_a_fraction_is_refused() {
        let s = base();
        let t = set_many_f64(&s, &[("solver.max_steps", 5000.0)]).unwrap();
        assert_eq!(t.solver.max_steps, 5000);
        let e = set_f64(&s, "solver.max_steps", 5000.5).unwrap_err();
        assert!(e.contains("solver.max_steps"), "{e}");
        // a float key given a whole number stays a float
        let t = set_f64(&s, "joints.fe.radius_m", 1.0).unwrap();
        assert_eq!(t.joints["fe"].radius_m, 1.0);
    }

    #[test]
    fn set_value_keeps_comments_and_the_file_valid() {
        let text = crate::presets::base();
        let t = set_value(text, "joints.ru.inertia_kg_m2", 4.5e-3, Some("calibrated")).unwrap();
        let s = crate::parse(&t, "t").unwrap();
        assert_eq!(s.simulation.model.joints()[1].inertia, 4.5e-3);
        assert!(t.contains("# calibrated"));
        assert_eq!(t.lines().count(), text.lines().count());
        let t = set_value(text, "muscle.rest_length_m", 0.2, None).unwrap();
        let line = t.lines().find(|l| l.starts_with("rest_length_m")).unwrap();
        let old = text
            .lines()
            .find(|l| l.starts_with("rest_length_m"))
            .unwrap();
        assert_eq!(line.split('#').nth(1), old.split('#').nth(1));
        assert!(set_value(text, "valves.nothing", 1.0, None).is_err());
        // a key the file leaves at its default is added to its table
        let t = set_value(text, "safety.relief_pressure_bar_abs", 6.0, None).unwrap();
        let relief = crate::parse(&t, "t")
            .unwrap()
            .simulation
            .model
            .relief()
            .unwrap();
        assert_eq!(relief.cracking, 6e5);
        let t = set_value(text, "initial.angles_deg.fe", 2.0, None).unwrap();
        assert_eq!(
            crate::parse(&t, "t").unwrap().spec.initial.angles_deg["fe"],
            2.0
        );
    }

    #[test]
    fn set_raw_adds_a_table_the_text_leaves_out_and_names_a_wrong_key() {
        // the base without its [safety] table
        let base = crate::presets::base();
        let start = base.find("\n[safety]").unwrap();
        let end = start + 1 + base[start + 1..].find("\n[").unwrap();
        let text = format!("{}{}", &base[..start], &base[end..]);
        assert!(!text.contains("[safety]"));
        let t = set_raw(&text, "safety.shutoff_response_ms", "20", None).unwrap();
        assert!(t.contains("[safety]"), "{t}");
        let s = crate::parse(&t, "t").unwrap();
        assert_eq!(s.safety.shutoff_response, 0.02);
        let e = set_raw(&text, "safety.colour", "1", None).unwrap_err();
        assert!(
            e.contains("safety.colour") && e.contains("no such key"),
            "{e}"
        );
        let e = set_raw(&text, "safety.shutoff_response_ms", "\"slow\"", None).unwrap_err();
        assert!(e.contains("safety.shutoff_response_ms"), "{e}");
    }

    #[test]
    fn a_per_muscle_force_factor_scales_that_muscle_only() {
        let text = crate::presets::base();
        let t = set_raw(text, "muscle.force_scale_per_muscle.fe_flex", "1.2", None).unwrap();
        let scaled = crate::parse(&t, "t").unwrap();
        let base = crate::parse(text, "b").unwrap();
        let (m, b) = (
            scaled.simulation.model.muscles(),
            base.simulation.model.muscles(),
        );
        assert_eq!(m[1].name, "fe_flex");
        assert_eq!(m[1].force_scale, 1.2 * b[1].force_scale);
        assert_eq!(m[0].force_scale, b[0].force_scale);
    }

    #[test]
    fn a_section_set_alone_gives_what_the_whole_spec_gives() {
        let s = crate::parse(&crate::presets::text("wrist-paper").unwrap(), "p")
            .unwrap()
            .spec;
        let cases: Vec<Vec<(&str, Value)>> = vec![
            vec![("joints.fe.radius_m", Value::Float(0.07))],
            vec![("solver.max_steps", Value::Float(5000.0))],
            vec![("solver.max_steps", Value::Float(5000.5))],
            vec![("schedule.hold_time_s", Value::Float(0.9))],
            vec![("schedule.colour", Value::Float(0.9))],
            vec![("schedule.kind", Value::String("mode9".into()))],
            vec![("initial.angles_deg.fe", Value::Float(3.0))],
            vec![("muscle.colour", Value::Float(1.0))],
            vec![("muscle.force_law", Value::Float(1.0))],
            vec![("safety.relief_pressure_bar_abs", Value::Float(6.0))],
            vec![("scenario.name", Value::String("x".into()))],
            vec![("plant.dofs", Value::Array(vec![Value::String("fe".into())]))],
            vec![(
                "reproduction.mode2_5hz.charge_effective_area_mm2",
                Value::Float(2.0),
            )],
            vec![("nothing.at_all", Value::Float(1.0))],
            vec![("joints", Value::Float(1.0))],
            vec![
                ("joints.fe.radius_m", Value::Float(0.07)),
                ("solver.rtol", Value::Float(1e-7)),
                ("joints.ru.inertia_kg_m2", Value::Float(4e-3)),
            ],
            vec![
                ("joints.fe.radius_m", Value::Float(0.07)),
                ("joints.fe.colour", Value::Float(1.0)),
            ],
        ];
        for pairs in cases {
            let by_section = set_many(&s, &pairs);
            let whole = set_whole(&s, &pairs);
            assert_eq!(by_section, whole, "{pairs:?}");
        }
        // and a read of one section gives what the whole spec holds
        let whole = to_toml(&s).unwrap();
        for key in [
            "joints.fe.radius_m",
            "solver.max_steps",
            "schedule.kind",
            "reproduction.mode2_5hz.charge_effective_area_mm2",
            "initial.angles_deg.ru",
        ] {
            let mut node = &whole;
            for step in steps(key).unwrap() {
                node = match (step, node) {
                    (Step::Key(k), Value::Table(t)) => &t[k],
                    _ => unreachable!(),
                };
            }
            assert_eq!(&get(&s, key).unwrap(), node, "{key}");
        }
        assert!(get(&s, "joints.fe.nothing").is_err());
        assert!(get(&s, "nothing.at_all").is_err());
    }

    #[test]
    fn paths_with_indices_parse() {
        assert_eq!(
            steps("s.entries[1].t").unwrap(),
            vec![
                Step::Key("s"),
                Step::Key("entries"),
                Step::Index(1),
                Step::Key("t")
            ]
        );
        assert!(steps("a..b").is_err());
        assert!(steps("a[x]").is_err());
    }
}
