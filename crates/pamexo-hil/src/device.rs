//! The device file: how a valve terminal's registers map onto the plant (TOML, checked like a
//! scenario: every error names the file, the line, the key, the value and what is allowed).
//!
//! A terminal has, per muscle, a 5/3 closed-centre valve with two solenoids (coils): `charge`
//! connects the muscle to the supply (port 14), `exhaust` to atmosphere (port 12), neither
//! blocks it. The supply shut-off / dump valve is one coil (energised: supply open; off: the
//! supply closes and the line vents, the fail-safe position), and the muscles' normally open
//! dump valves another (energised: held closed; off: every muscle vents). With every output off
//! (a watchdog timeout, a loss of power) the plant is vented. All these coils form one block, written in one request.
//! Analog inputs (pressures, gauge, linear scaling from a raw range) and encoders (32-bit
//! counts in two registers, high word first, with an optional 32-bit rate in counts/s) are
//! input registers, read in one request with a sample counter that the terminal advances with
//! every new sample. The host writes a counter to the watchdog register every period; the
//! terminal's own watchdog takes its safe state when no write arrives for `timeout_ms`.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;
use std::net::SocketAddr;

/// The shipped example: a Festo-CPX-style terminal layout.
pub const EXAMPLE_DEVICE: &str = include_str!("../../../examples/cpx-device.toml");

/// A numeric `HOST:PORT` (device files, `--address`, `--listen`); the message quotes what was
/// given.
pub fn parse_address(text: &str) -> Result<SocketAddr, String> {
    text.parse().map_err(|_| {
        format!("{text:?}: expected HOST:PORT with a numeric IP address, like \"127.0.0.1:5020\"")
    })
}

/// An unusable device file: where and why.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceError {
    /// File or built-in name.
    pub origin: String,
    /// 1-based line, where known.
    pub line: Option<usize>,
    /// Key path, value and what is allowed.
    pub message: String,
}

impl fmt::Display for DeviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{l}: {}", self.origin, self.message),
            None => write!(f, "{}: {}", self.origin, self.message),
        }
    }
}

impl std::error::Error for DeviceError {}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    device: DeviceSpec,
    watchdog: WatchdogSpec,
    valves: BTreeMap<String, ValveSpec>,
    supply: SupplySpec,
    inputs: InputsSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DeviceSpec {
    #[serde(default)]
    name: String,
    address: String,
    #[serde(default = "one")]
    unit_id: u8,
    #[serde(default = "connect_ms")]
    connect_timeout_ms: f64,
    #[serde(default = "response_ms")]
    response_timeout_ms: f64,
}

fn one() -> u8 {
    1
}
fn connect_ms() -> f64 {
    500.0
}
fn response_ms() -> f64 {
    5.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WatchdogSpec {
    register: u16,
    timeout_ms: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ValveSpec {
    charge_coil: u16,
    exhaust_coil: u16,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SupplySpec {
    shutoff_coil: u16,
    dump_coil: u16,
    regulator_register: Option<u16>,
    #[serde(default = "milli")]
    regulator_bar_per_count: f64,
}

fn milli() -> f64 {
    1e-3
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct InputsSpec {
    sequence_register: u16,
    time_register: Option<u16>,
    pressure: Vec<PressureSpec>,
    encoder: Vec<EncoderSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PressureSpec {
    name: String,
    register: u16,
    raw_min: u16,
    raw_max: u16,
    bar_at_raw_min: f64,
    bar_at_raw_max: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EncoderSpec {
    dof: String,
    register: u16,
    counts_per_rev: f64,
    #[serde(default)]
    zero_counts: i64,
    #[serde(default = "plus")]
    direction: i8,
    rate_register: Option<u16>,
}

fn plus() -> i8 {
    1
}

/// One analog pressure input: gauge bar linear in the raw value over [raw_min, raw_max];
/// outside that range the value is invalid (a wire break reads below it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Analog {
    /// Input register.
    pub register: u16,
    /// Smallest valid raw value.
    pub raw_min: u16,
    /// Largest valid raw value.
    pub raw_max: u16,
    /// Gauge pressure at `raw_min`, bar.
    pub bar_min: f64,
    /// Gauge pressure at `raw_max`, bar.
    pub bar_max: f64,
}

impl Analog {
    /// Gauge pressure, Pa, of a raw value, and whether it is valid.
    pub fn decode(&self, raw: u16) -> (f64, bool) {
        let valid = raw >= self.raw_min && raw <= self.raw_max;
        let share = (f64::from(raw) - f64::from(self.raw_min))
            / (f64::from(self.raw_max) - f64::from(self.raw_min));
        (
            (self.bar_min + share * (self.bar_max - self.bar_min)) * 1e5,
            valid,
        )
    }

    /// The raw value of a gauge pressure, Pa (clamped to the valid range, rounded).
    pub fn encode(&self, gauge: f64) -> u16 {
        let share = (gauge / 1e5 - self.bar_min) / (self.bar_max - self.bar_min);
        let raw =
            f64::from(self.raw_min) + share * (f64::from(self.raw_max) - f64::from(self.raw_min));
        raw.round()
            .clamp(f64::from(self.raw_min), f64::from(self.raw_max)) as u16
    }
}

/// One angle encoder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Encoder {
    /// First of the two input registers of the count (high word first).
    pub register: u16,
    /// Counts per revolution.
    pub counts_per_rev: f64,
    /// Count at angle 0.
    pub zero_counts: i64,
    /// +1 or -1: the sign of the angle per count.
    pub direction: f64,
    /// First of the two input registers of the rate, counts/s, if the module gives one.
    pub rate_register: Option<u16>,
}

impl Encoder {
    /// rad per count.
    pub fn rad_per_count(&self) -> f64 {
        self.direction * std::f64::consts::TAU / self.counts_per_rev
    }
}

/// A checked device file.
#[derive(Debug, Clone, PartialEq)]
pub struct Device {
    /// The file or built-in name.
    pub origin: String,
    /// Display name.
    pub name: String,
    /// Where the terminal listens.
    pub address: SocketAddr,
    /// Modbus unit identifier.
    pub unit_id: u8,
    /// Connection timeout, s.
    pub connect_timeout: f64,
    /// Response timeout of every request, s.
    pub response_timeout: f64,
    /// Holding register of the watchdog.
    pub watchdog_register: u16,
    /// The terminal's watchdog timeout, s.
    pub watchdog_timeout: f64,
    /// (charge, exhaust) coils per muscle, in the model's muscle order.
    pub valves: Vec<(u16, u16)>,
    /// The supply shut-off coil.
    pub shutoff_coil: u16,
    /// The muscles' dump coil (energised: the normally open dump valves held closed).
    pub dump_coil: u16,
    /// The regulator's setpoint register (gauge), if the terminal sets the supply.
    pub regulator: Option<(u16, f64)>,
    /// The input register of the sample counter.
    pub sequence_register: u16,
    /// The first of two input registers with the terminal's sample time, µs (unsigned 32-bit,
    /// high word first, wrapping), if it gives one.
    pub time_register: Option<u16>,
    /// Pressure input per muscle, in the model's muscle order.
    pub pressure: Vec<Analog>,
    /// The supply line's pressure input.
    pub supply: Analog,
    /// Encoder per DOF, in the model's DOF order.
    pub encoders: Vec<Encoder>,
}

impl Device {
    /// The first coil and the length of the coil block.
    pub fn coil_block(&self) -> (u16, u16) {
        let coils = self.coils();
        let lo = *coils.iter().min().expect("at least the supply coils");
        let hi = *coils.iter().max().expect("at least the supply coils");
        (lo, hi - lo + 1)
    }

    fn coils(&self) -> Vec<u16> {
        let mut c: Vec<u16> = self.valves.iter().flat_map(|(a, b)| [*a, *b]).collect();
        c.push(self.shutoff_coil);
        c.push(self.dump_coil);
        c
    }

    /// Every input register the map uses.
    fn input_registers(&self) -> Vec<u16> {
        let mut regs = vec![self.sequence_register, self.supply.register];
        if let Some(r) = self.time_register {
            regs.extend([r, r + 1]);
        }
        regs.extend(self.pressure.iter().map(|a| a.register));
        for e in &self.encoders {
            regs.extend([e.register, e.register + 1]);
            if let Some(r) = e.rate_register {
                regs.extend([r, r + 1]);
            }
        }
        regs
    }

    /// The first input register and the length of the input block.
    pub fn input_block(&self) -> (u16, u16) {
        let regs = self.input_registers();
        let lo = *regs.iter().min().expect("registers");
        let hi = *regs.iter().max().expect("registers");
        (lo, hi - lo + 1)
    }

    /// [`Device::load`] against the muscles and DOFs of `model`.
    pub fn load_for(arg: &str, model: &pamexo_model::Model) -> Result<Device, DeviceError> {
        let muscles: Vec<String> = model.muscles().iter().map(|m| m.name.clone()).collect();
        Device::load(arg, &muscles, model.dof_names())
    }

    /// Reads and checks a device file, or `example` for the shipped one, against the muscle
    /// and DOF names of the plant.
    pub fn load(arg: &str, muscles: &[String], dofs: &[String]) -> Result<Device, DeviceError> {
        let (text, origin) = if arg == "example" {
            (
                EXAMPLE_DEVICE.to_string(),
                "example device (examples/cpx-device.toml)".to_string(),
            )
        } else {
            let text = std::fs::read_to_string(arg).map_err(|e| DeviceError {
                origin: arg.to_string(),
                line: None,
                message: format!("cannot read it: {e} (expected a device file, or `example`)"),
            })?;
            (text, arg.to_string())
        };
        Device::parse(&text, &origin, muscles, dofs)
    }

    /// Checks a device file's text.
    pub fn parse(
        text: &str,
        origin: &str,
        muscles: &[String],
        dofs: &[String],
    ) -> Result<Device, DeviceError> {
        let fail = Fail { text, origin };
        let f: File =
            serde_path_to_error::deserialize(toml::Deserializer::new(text)).map_err(|e| {
                let key = e.path().to_string();
                let inner = e.into_inner();
                let line = inner
                    .span()
                    .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
                // a syntax error belongs to no key (the path is then ".")
                let message = match key.as_str() {
                    "" | "." => format!("not a TOML file: {}", inner.message().trim()),
                    _ => format!("key {key}: {}", inner.message().trim()),
                };
                DeviceError {
                    origin: origin.to_string(),
                    line,
                    message,
                }
            })?;
        let address = parse_address(&f.device.address).map_err(|m| fail.at("device.address", m))?;
        let ms = |path: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(v * 1e-3)
            } else {
                Err(fail.at(path, format!("{v}: must lie in [{lo}, {hi}] ms")))
            }
        };
        let connect_timeout = ms(
            "device.connect_timeout_ms",
            f.device.connect_timeout_ms,
            1.0,
            60_000.0,
        )?;
        let response_timeout = ms(
            "device.response_timeout_ms",
            f.device.response_timeout_ms,
            0.1,
            10_000.0,
        )?;
        let watchdog_timeout = ms("watchdog.timeout_ms", f.watchdog.timeout_ms, 1.0, 10_000.0)?;
        let valves = valve_coils(&fail, &f.valves, muscles)?;
        let (pressure, supply) = pressure_inputs(&fail, &f.inputs.pressure, muscles)?;
        let encoders = encoders(&fail, &f.inputs.encoder, dofs)?;
        let bpc = f.supply.regulator_bar_per_count;
        if !(bpc.is_finite() && bpc > 0.0) {
            return Err(fail.at(
                "supply.regulator_bar_per_count",
                format!("{bpc}: must be finite and positive"),
            ));
        }
        check_layout(&fail, &f, muscles)?;
        let device = Device {
            origin: origin.to_string(),
            name: if f.device.name.is_empty() {
                origin.to_string()
            } else {
                f.device.name
            },
            address,
            unit_id: f.device.unit_id,
            connect_timeout,
            response_timeout,
            watchdog_register: f.watchdog.register,
            watchdog_timeout,
            valves,
            shutoff_coil: f.supply.shutoff_coil,
            dump_coil: f.supply.dump_coil,
            regulator: f.supply.regulator_register.map(|r| (r, bpc)),
            sequence_register: f.inputs.sequence_register,
            time_register: f.inputs.time_register,
            pressure,
            supply,
            encoders,
        };
        Ok(device)
    }
}

/// Where one address of the map is used: (address, key path).
type Uses = Vec<(u16, String)>;

/// The addresses of the file's coils, holding registers and input registers, each with the key
/// that uses it; a two-register value (a 32-bit count or time, high word first) uses its
/// address and the next, so it must start at 65534 or below.
fn addresses(f: &File, muscles: &[String]) -> Result<(Uses, Uses, Uses), (String, String)> {
    let mut coils: Uses = Vec::new();
    for m in muscles {
        if let Some(v) = f.valves.get(m) {
            coils.push((v.charge_coil, format!("valves.{m}.charge_coil")));
            coils.push((v.exhaust_coil, format!("valves.{m}.exhaust_coil")));
        }
    }
    coils.push((f.supply.shutoff_coil, "supply.shutoff_coil".into()));
    coils.push((f.supply.dump_coil, "supply.dump_coil".into()));
    let mut holding: Uses = vec![(f.watchdog.register, "watchdog.register".into())];
    if let Some(r) = f.supply.regulator_register {
        holding.push((r, "supply.regulator_register".into()));
    }
    let mut inputs: Uses = vec![(
        f.inputs.sequence_register,
        "inputs.sequence_register".into(),
    )];
    let mut pair = |r: u16, path: String| {
        if r == u16::MAX {
            return Err((path, format!("{r}: must be at most 65534 (two registers)")));
        }
        inputs.push((r, path.clone()));
        inputs.push((r + 1, path));
        Ok(())
    };
    if let Some(r) = f.inputs.time_register {
        pair(r, "inputs.time_register".into())?;
    }
    for (j, e) in f.inputs.encoder.iter().enumerate() {
        pair(e.register, format!("inputs.encoder[{j}].register"))?;
        if let Some(r) = e.rate_register {
            pair(r, format!("inputs.encoder[{j}].rate_register"))?;
        }
    }
    for (j, p) in f.inputs.pressure.iter().enumerate() {
        inputs.push((p.register, format!("inputs.pressure[{j}].register")));
    }
    Ok((coils, holding, inputs))
}

/// No coil or register serves twice, and the coils and the input registers each fit the one
/// request that writes or reads them every period (64 coils, 125 registers; the holding
/// registers are written one by one). Each refusal is at the key that uses the address a
/// second time, or at the one farthest from its block's start.
fn check_layout(fail: &Fail, f: &File, muscles: &[String]) -> Result<(), DeviceError> {
    let (coils, holding, inputs) = addresses(f, muscles).map_err(|(p, m)| fail.at(&p, m))?;
    for (what, uses, most) in [
        ("coil", coils, Some(64)),
        ("holding register", holding, None),
        ("input register", inputs, Some(125)),
    ] {
        let mut sorted: Vec<&(u16, String)> = uses.iter().collect();
        sorted.sort_by_key(|(a, _)| *a); // stable: the file's order within one address
        if let Some(w) = sorted.windows(2).find(|w| w[0].0 == w[1].0) {
            // at the use further down the file
            let line = |path: &str| line_of_key(fail.text, path);
            let (first, again) = if line(&w[1].1) >= line(&w[0].1) {
                (w[0], w[1])
            } else {
                (w[1], w[0])
            };
            return Err(fail.at(
                &again.1,
                format!("{what} {} serves twice (also {})", again.0, first.1),
            ));
        }
        let (lo, hi) = (sorted[0], sorted[sorted.len() - 1]);
        let n = u32::from(hi.0) - u32::from(lo.0) + 1;
        if most.is_some_and(|most| n > most) {
            return Err(fail.at(
                &hi.1,
                format!(
                    "{}: the {what}s span {n} addresses from {} ({}): at most {} (one request)",
                    hi.0,
                    lo.0,
                    lo.1,
                    most.unwrap_or(0)
                ),
            ));
        }
    }
    Ok(())
}

/// The 1-based line of the key `path` (`a.b[2].c`) in `text`, or of its nearest parent found.
fn line_of_key(text: &str, path: &str) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut item: &toml_edit::Item = doc.as_item();
    let mut span = None;
    for part in path.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, i)) => (n, i.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        let Some(next) = item.get(name) else { break };
        item = next;
        if let Some(i) = index {
            match item.as_array_of_tables().and_then(|a| a.get(i)) {
                Some(t) => {
                    span = t.span().or(span);
                    let Some(found) = item.get(i) else { break };
                    item = found;
                    continue;
                }
                None => break,
            }
        }
        span = item.span().or_else(|| first_child_span(item)).or(span);
    }
    span.map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
}

/// The earliest span among a table's entries: where an implicit table (`[valves]` written
/// only as `[valves.fe_ext]`, ...) begins.
fn first_child_span(item: &toml_edit::Item) -> Option<std::ops::Range<usize>> {
    item.as_table_like()?
        .iter()
        .filter_map(|(_, v)| v.span().or_else(|| first_child_span(v)))
        .min_by_key(|s| s.start)
}

/// An error in a device file at a key path, with the key's line.
struct Fail<'a> {
    text: &'a str,
    origin: &'a str,
}

impl Fail<'_> {
    fn at(&self, path: &str, message: String) -> DeviceError {
        DeviceError {
            origin: self.origin.to_string(),
            line: line_of_key(self.text, path),
            message: format!("{path}: {message}"),
        }
    }
}

/// `[valves.<muscle>]`: (charge, exhaust) coils of each of `muscles`, in order, and no other.
fn valve_coils(
    fail: &Fail,
    specs: &BTreeMap<String, ValveSpec>,
    muscles: &[String],
) -> Result<Vec<(u16, u16)>, DeviceError> {
    if let Some(extra) = specs.keys().find(|k| !muscles.contains(k)) {
        return Err(fail.at(
            &format!("valves.{extra}"),
            format!("not a muscle of the plant ({})", muscles.join(", ")),
        ));
    }
    let mut valves = Vec::new();
    for m in muscles {
        let v = specs.get(m).ok_or_else(|| {
            fail.at(
                "valves",
                format!(
                    "no valve for muscle {m:?}: the plant's muscles are {}",
                    muscles.join(", ")
                ),
            )
        })?;
        valves.push((v.charge_coil, v.exhaust_coil));
    }
    Ok(valves)
}

/// `[[inputs.pressure]]`: one analog input per muscle of `muscles` (in order) and the supply's.
fn pressure_inputs(
    fail: &Fail,
    inputs: &[PressureSpec],
    muscles: &[String],
) -> Result<(Vec<Analog>, Analog), DeviceError> {
    let mut analog = BTreeMap::new();
    for (j, p) in inputs.iter().enumerate() {
        let path = format!("inputs.pressure[{j}]");
        if p.raw_max <= p.raw_min {
            return Err(fail.at(
                &format!("{path}.raw_max"),
                format!("{}: must exceed raw_min ({})", p.raw_max, p.raw_min),
            ));
        }
        if !(p.bar_at_raw_min.is_finite()
            && p.bar_at_raw_max.is_finite()
            && p.bar_at_raw_max > p.bar_at_raw_min)
        {
            return Err(fail.at(
                &format!("{path}.bar_at_raw_max"),
                format!(
                    "{}: must be finite and exceed bar_at_raw_min ({})",
                    p.bar_at_raw_max, p.bar_at_raw_min
                ),
            ));
        }
        if analog
            .insert(
                p.name.clone(),
                Analog {
                    register: p.register,
                    raw_min: p.raw_min,
                    raw_max: p.raw_max,
                    bar_min: p.bar_at_raw_min,
                    bar_max: p.bar_at_raw_max,
                },
            )
            .is_some()
        {
            return Err(fail.at(
                &format!("{path}.name"),
                format!("{:?} appears twice", p.name),
            ));
        }
    }
    let mut pressure = Vec::new();
    for m in muscles {
        pressure.push(*analog.get(m).ok_or_else(|| {
            fail.at(
                "inputs.pressure",
                format!(
                    "no pressure input named {m:?}: one per muscle ({}) and one named \"supply\"",
                    muscles.join(", ")
                ),
            )
        })?);
    }
    let supply = *analog.get("supply").ok_or_else(|| {
        fail.at(
            "inputs.pressure",
            "no pressure input named \"supply\" (the supply line)".into(),
        )
    })?;
    Ok((pressure, supply))
}

/// `[[inputs.encoder]]`: one encoder per DOF of `dofs`, in order.
fn encoders(
    fail: &Fail,
    inputs: &[EncoderSpec],
    dofs: &[String],
) -> Result<Vec<Encoder>, DeviceError> {
    let mut encoders = Vec::new();
    for d in dofs {
        let (j, e) = inputs
            .iter()
            .enumerate()
            .find(|(_, e)| &e.dof == d)
            .ok_or_else(|| {
                fail.at(
                    "inputs.encoder",
                    format!(
                        "no encoder for DOF {d:?}: one per DOF ({})",
                        dofs.join(", ")
                    ),
                )
            })?;
        let path = format!("inputs.encoder[{j}]");
        if !(e.counts_per_rev.is_finite() && e.counts_per_rev >= 4.0) {
            return Err(fail.at(
                &format!("{path}.counts_per_rev"),
                format!("{}: must be at least 4", e.counts_per_rev),
            ));
        }
        // the count is a 32-bit register pair: the zero must be a count it can hold, and a
        // turn must fit in it
        if !(i64::from(i32::MIN)..=i64::from(i32::MAX)).contains(&e.zero_counts) {
            return Err(fail.at(
                &format!("{path}.zero_counts"),
                format!(
                    "{}: must be a 32-bit count, {} to {}",
                    e.zero_counts,
                    i32::MIN,
                    i32::MAX
                ),
            ));
        }
        if e.counts_per_rev > f64::from(i32::MAX) {
            return Err(fail.at(
                &format!("{path}.counts_per_rev"),
                format!(
                    "{}: must be at most {} (a turn within the 32-bit count)",
                    e.counts_per_rev,
                    i32::MAX
                ),
            ));
        }
        if e.direction != 1 && e.direction != -1 {
            return Err(fail.at(
                &format!("{path}.direction"),
                format!("{}: must be 1 or -1", e.direction),
            ));
        }
        encoders.push(Encoder {
            register: e.register,
            counts_per_rev: e.counts_per_rev,
            zero_counts: e.zero_counts,
            direction: f64::from(e.direction),
            rate_register: e.rate_register,
        });
    }
    Ok(encoders)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> (Vec<String>, Vec<String>) {
        (
            ["fe_ext", "fe_flex", "ru_uln", "ru_rad"]
                .map(String::from)
                .to_vec(),
            ["fe", "ru"].map(String::from).to_vec(),
        )
    }

    #[test]
    fn the_example_is_valid() {
        let (m, d) = names();
        let dev = Device::parse(EXAMPLE_DEVICE, "example", &m, &d).unwrap();
        assert_eq!(dev.valves.len(), 4);
        assert_eq!(dev.encoders.len(), 2);
        let (_, n) = dev.coil_block();
        assert_eq!(n, 10);
    }

    #[test]
    fn analog_scaling_round_trips_and_flags_a_wire_break() {
        let a = Analog {
            register: 0,
            raw_min: 1000,
            raw_max: 31000,
            bar_min: 0.0,
            bar_max: 10.0,
        };
        let raw = a.encode(5.0e5);
        let (p, ok) = a.decode(raw);
        assert!(ok && (p - 5.0e5).abs() < 20.0, "{p}");
        assert!(!a.decode(0).1);
        assert!(!a.decode(31001).1);
    }

    #[test]
    fn errors_name_the_line_the_key_and_the_value() {
        let (m, d) = names();
        let bad = EXAMPLE_DEVICE.replace("timeout_ms = 50  ", "timeout_ms = -3  ");
        let e = Device::parse(&bad, "dev.toml", &m, &d).unwrap_err();
        let line = bad
            .lines()
            .position(|l| l.starts_with("timeout_ms = -3"))
            .unwrap()
            + 1;
        assert_eq!(e.line, Some(line), "{e}");
        assert!(e.to_string().contains("watchdog.timeout_ms: -3"), "{e}");
        let bad = EXAMPLE_DEVICE.replace("exhaust_coil = 1\n", "exhaust_coil = 0\n");
        let e = Device::parse(&bad, "dev.toml", &m, &d).unwrap_err();
        assert!(e.to_string().contains("coil 0 serves twice"), "{e}");
        let bad = EXAMPLE_DEVICE.replace("127.0.0.1:5020", "localhost");
        let e = Device::parse(&bad, "dev.toml", &m, &d).unwrap_err();
        assert!(
            e.to_string().contains("device.address: \"localhost\""),
            "{e}"
        );
        assert_eq!(
            e.line,
            Some(bad.lines().position(|l| l.starts_with("address")).unwrap() + 1)
        );
        let bad = EXAMPLE_DEVICE.replace("[valves.ru_rad]", "[valves.ru_radial]");
        let e = Device::parse(&bad, "dev.toml", &m, &d).unwrap_err();
        assert!(e.to_string().contains("ru_rad"), "{e}");
        // a syntax error is not blamed on a key
        let bad = EXAMPLE_DEVICE.replace("connect_timeout_ms = 500", "connect_timeout_ms = 00");
        let e = Device::parse(&bad, "dev.toml", &m, &d).unwrap_err();
        assert!(e.to_string().contains("not a TOML file"), "{e}");
        assert!(!e.to_string().contains("key ."), "{e}");
        assert_eq!(
            e.line,
            Some(
                bad.lines()
                    .position(|l| l.starts_with("connect_timeout_ms"))
                    .unwrap()
                    + 1
            ),
            "{e}"
        );
        let bad = EXAMPLE_DEVICE.replace("raw_max = 32000", "raw_max = \"lots\"");
        let e = Device::parse(&bad, "dev.toml", &m, &d).unwrap_err();
        assert!(e.line.is_some() && e.to_string().contains("raw_max"), "{e}");
        // a zero no 32-bit count can hold, at its own line
        let bad = EXAMPLE_DEVICE.replacen("zero_counts = 0 ", "zero_counts = 100000000000 ", 1);
        let e = Device::parse(&bad, "dev.toml", &m, &d).unwrap_err();
        assert!(
            e.to_string()
                .contains("inputs.encoder[0].zero_counts: 100000000000: must be a 32-bit count"),
            "{e}"
        );
        assert_eq!(
            e.line,
            Some(
                bad.lines()
                    .position(|l| l.starts_with("zero_counts = 1"))
                    .unwrap()
                    + 1
            )
        );
    }

    /// The 1-based line of the first line of `text` that starts with `start`.
    fn line(text: &str, start: &str) -> usize {
        text.lines().position(|l| l.starts_with(start)).unwrap() + 1
    }

    #[test]
    fn a_layout_error_names_the_key_that_uses_the_address_again_at_its_line() {
        let (m, d) = names();
        let cases: &[(&str, &str, &str, &str)] = &[
            // (replace, with, the message's text, the line that starts with)
            (
                "exhaust_coil = 3\n",
                "exhaust_coil = 2\n",
                "valves.fe_flex.exhaust_coil: coil 2 serves twice (also valves.fe_flex.charge_coil)",
                "exhaust_coil = 2",
            ),
            (
                "dump_coil = 9 ",
                "dump_coil = 8 ",
                "supply.dump_coil: coil 8 serves twice (also supply.shutoff_coil)",
                "dump_coil = 8",
            ),
            (
                "# regulator_register = 101",
                "regulator_register = 100",
                "supply.regulator_register: holding register 100 serves twice (also watchdog.register)",
                "regulator_register = 100",
            ),
            (
                "time_register = 14 ",
                "time_register = 5 ",
                "inputs.pressure[4].register: input register 5 serves twice (also inputs.time_register)",
                "register = 5",
            ),
            (
                "rate_register = 12",
                "rate_register = 65535",
                "inputs.encoder[1].rate_register: 65535: must be at most 65534 (two registers)",
                "rate_register = 65535",
            ),
            (
                "rate_register = 12",
                "rate_register = 400",
                "inputs.encoder[1].rate_register: 401: the input registers span 402 addresses from 0 (inputs.sequence_register): at most 125",
                "rate_register = 400",
            ),
            (
                "shutoff_coil = 8 ",
                "shutoff_coil = 80 ",
                "supply.shutoff_coil: 80: the coils span 81 addresses",
                "shutoff_coil = 80",
            ),
            // a misspelt valve at its own table, a missing one at the first valve table
            (
                "[valves.ru_rad]",
                "[valves.ru_radial]",
                "valves.ru_radial: not a muscle of the plant",
                "[valves.ru_radial]",
            ),
            (
                "[valves.ru_rad]\ncharge_coil = 6\nexhaust_coil = 7\n",
                "",
                "valves: no valve for muscle \"ru_rad\"",
                "[valves.fe_ext]",
            ),
        ];
        for (from, to, message, at) in cases {
            assert!(EXAMPLE_DEVICE.contains(from), "{from}");
            let bad = EXAMPLE_DEVICE.replacen(from, to, 1);
            let e = Device::parse(&bad, "dev.toml", &m, &d).unwrap_err();
            assert!(e.to_string().contains(message), "{from}: {e}");
            assert_eq!(e.line, Some(line(&bad, at)), "{from}: {e}");
        }
    }
}
