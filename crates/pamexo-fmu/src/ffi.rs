//! The FMI 2.0 C interface (co-simulation), written by hand over [`Instance`]: the standard's
//! `fmi2Functions.h` signatures, with its types spelled as Rust's C types. Every entry point
//! catches panics (none may cross the C boundary) and reports errors through the importer's
//! logger with the instance's name.
//!
//! Model exchange is not offered: see the crate's documentation for why.

#![allow(non_snake_case)] // the FMI names
#![allow(clippy::missing_safety_doc)] // the importer's contract is the FMI standard's

use crate::instance::{Instance, Snapshot};
use std::ffi::{c_char, c_double, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

type Status = c_int;
const OK: Status = 0;
const WARNING: Status = 1;
const ERROR: Status = 3;
const FATAL: Status = 4;

type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct Callbacks {
    logger: Option<Logger>,
    allocate: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    environment: *mut c_void,
}

/// What an `fmi2Component` points to.
pub struct Component {
    name: CString,
    logger: Option<Logger>,
    environment: *mut c_void,
    instance: Instance,
    logging: bool,
    last_status: Status,
}

impl Component {
    /// Errors always; warnings and below only with debug logging on.
    fn log(&self, status: Status, message: &str) {
        if status < ERROR && !self.logging {
            return;
        }
        if let Some(logger) = self.logger {
            let msg = CString::new(message.replace('\0', " ")).unwrap_or_default();
            let category = if status >= ERROR {
                c"logStatusError"
            } else {
                c"logAll"
            };
            // SAFETY: the importer's logger, called as fmi2Functions.h declares it, with a
            // plain "%s" format so the message is never taken as one.
            unsafe {
                logger(
                    self.environment,
                    self.name.as_ptr(),
                    status,
                    category.as_ptr(),
                    c"%s".as_ptr(),
                    msg.as_ptr(),
                );
            }
        }
    }

    fn result(&mut self, r: Result<(), String>) -> Status {
        self.last_status = match r {
            Ok(()) => OK,
            Err(e) => {
                self.log(ERROR, &e);
                ERROR
            }
        };
        self.last_status
    }
}

/// Runs `f` on the component, turning a null pointer or a panic into an error status.
unsafe fn with(c: *mut c_void, f: impl FnOnce(&mut Component) -> Status) -> Status {
    if c.is_null() {
        return ERROR;
    }
    // SAFETY: a non-null fmi2Component is a pointer fmi2Instantiate returned.
    let comp = unsafe { &mut *(c as *mut Component) };
    match catch_unwind(AssertUnwindSafe(|| f(comp))) {
        Ok(s) => s,
        Err(_) => {
            comp.log(FATAL, "internal error (a panic in pamexo)");
            FATAL
        }
    }
}

unsafe fn slice<'a, T>(p: *const T, n: usize) -> &'a [T] {
    if n == 0 || p.is_null() {
        &[]
    } else {
        // SAFETY: the importer passes arrays of n elements.
        unsafe { std::slice::from_raw_parts(p, n) }
    }
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> &'a mut [T] {
    if n == 0 || p.is_null() {
        &mut []
    } else {
        // SAFETY: the importer passes arrays of n elements.
        unsafe { std::slice::from_raw_parts_mut(p, n) }
    }
}

/// The scenario text of the FMU's resources, from the `file://` URI of its resource folder.
fn read_resources(location: &str) -> Result<String, String> {
    let path = location
        .strip_prefix("file://")
        .map(|p| p.strip_prefix("localhost").unwrap_or(p))
        .unwrap_or(location);
    let path = percent_decode(path);
    let file = std::path::Path::new(&path).join("scenario.toml");
    std::fs::read_to_string(&file)
        .map_err(|e| format!("{}: cannot read the FMU's scenario: {e}", file.display()))
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let Ok(v) = u8::from_str_radix(&s[i + 1..i + 3], 16) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const Callbacks,
    _visible: c_int,
    logging_on: c_int,
) -> *mut c_void {
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: the importer passes NUL-terminated strings.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let (logger, environment) = if functions.is_null() {
        (None, std::ptr::null_mut())
    } else {
        // SAFETY: a pointer to the importer's fmi2CallbackFunctions.
        let f = unsafe { &*functions };
        (f.logger, f.environment)
    };
    let name = CString::new(text(instance_name)).unwrap_or_default();
    let result = catch_unwind(|| -> Result<Instance, String> {
        if fmu_type != 1 {
            return Err("this FMU is for co-simulation only (fmi2CoSimulation)".into());
        }
        let scenario = read_resources(&text(resource_location))?;
        Instance::new(&scenario, &text(guid))
    });
    let instance = match result {
        Ok(Ok(i)) => i,
        other => {
            let message = match other {
                Ok(Err(e)) => e,
                _ => "internal error (a panic in pamexo)".into(),
            };
            if let Some(logger) = logger {
                let msg = CString::new(message).unwrap_or_default();
                // SAFETY: as in Component::log.
                unsafe {
                    logger(
                        environment,
                        name.as_ptr(),
                        ERROR,
                        c"logStatusError".as_ptr(),
                        c"%s".as_ptr(),
                        msg.as_ptr(),
                    )
                };
            }
            return std::ptr::null_mut();
        }
    };
    Box::into_raw(Box::new(Component {
        name,
        logger,
        environment,
        instance,
        logging: logging_on != 0,
        last_status: OK,
    })) as *mut c_void
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        // SAFETY: a pointer fmi2Instantiate returned, freed once.
        drop(unsafe { Box::from_raw(c as *mut Component) });
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    on: c_int,
    _n: usize,
    _categories: *const *const c_char,
) -> Status {
    unsafe {
        with(c, |comp| {
            comp.logging = on != 0;
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    tolerance_defined: c_int,
    tolerance: c_double,
    start_time: c_double,
    _stop_defined: c_int,
    _stop_time: c_double,
) -> Status {
    unsafe {
        with(c, |comp| {
            let tol = (tolerance_defined != 0).then_some(tolerance);
            let r = comp.instance.setup(tol, start_time);
            comp.result(r)
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *mut c_double,
) -> Status {
    unsafe {
        with(c, |comp| {
            let (vr, out) = (slice(vr, n), slice_mut(value, n));
            let r = comp.instance.get_reals(vr, out);
            comp.result(r)
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *mut c_int,
) -> Status {
    unsafe {
        with(c, |comp| {
            let (vr, out) = (slice(vr, n), slice_mut(value, n));
            let r = vr.iter().zip(out.iter_mut()).try_for_each(|(r, o)| {
                *o = comp.instance.get_integer(*r)?;
                Ok(())
            });
            comp.result(r)
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: *mut c_void, state: *mut *mut c_void) -> Status {
    unsafe {
        with(c, |comp| {
            if state.is_null() {
                return comp.result(Err("fmi2GetFMUstate: null state pointer".into()));
            }
            let snap = Box::new(comp.instance.snapshot());
            let old = *state;
            if !old.is_null() {
                // SAFETY: a state this FMU gave out before: reuse means replace.
                drop(Box::from_raw(old as *mut Snapshot));
            }
            *state = Box::into_raw(snap) as *mut c_void;
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: *mut c_void, state: *mut c_void) -> Status {
    unsafe {
        with(c, |comp| {
            if state.is_null() {
                return comp.result(Err("fmi2SetFMUstate: null state".into()));
            }
            // SAFETY: a state fmi2GetFMUstate gave out.
            let snap = &*(state as *const Snapshot);
            comp.instance.restore(snap);
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: *mut c_void, state: *mut *mut c_void) -> Status {
    unsafe {
        with(c, |_| {
            if !state.is_null() && !(*state).is_null() {
                // SAFETY: a state fmi2GetFMUstate gave out, freed once.
                drop(Box::from_raw(*state as *mut Snapshot));
                *state = std::ptr::null_mut();
            }
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: *mut c_void, _kind: c_int, value: *mut Status) -> Status {
    unsafe {
        with(c, |comp| {
            if !value.is_null() {
                *value = comp.last_status;
            }
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut c_double,
) -> Status {
    unsafe {
        with(c, |comp| {
            // fmi2LastSuccessfulTime = 2
            if kind == 2 && !value.is_null() {
                *value = comp.instance.time();
                OK
            } else {
                comp.log(WARNING, "fmi2GetRealStatus: only fmi2LastSuccessfulTime");
                ERROR
            }
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut c_int,
) -> Status {
    unsafe {
        with(c, |comp| {
            // fmi2Terminated = 3: this FMU never ends a simulation by itself
            if kind == 3 && !value.is_null() {
                *value = 0;
                OK
            } else {
                comp.result(Err("fmi2GetBooleanStatus: only fmi2Terminated".into()))
            }
        })
    }
}

/// Entry points that hand their call to one method of the [`Instance`] and report its result.
macro_rules! delegated {
    ($($name:ident($($arg:ident: $ty:ty),*) => $method:ident($($pass:ident),*);)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: *mut c_void, $($arg: $ty),*) -> Status {
            unsafe {
                with(c, |comp| {
                    let r = comp.instance.$method($($pass),*);
                    comp.result(r)
                })
            }
        }
    )*};
}

delegated! {
    fmi2ExitInitializationMode() => exit_initialization();
    fmi2Reset() => reset();
    fmi2DoStep(t: c_double, h: c_double, _no_rollback: c_int) => do_step(t, h);
}

/// Entry points with nothing to do in this FMU's life cycle.
macro_rules! nothing_to_do {
    ($($name:ident;)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: *mut c_void) -> Status {
            unsafe { with(c, |_| OK) }
        }
    )*};
}

nothing_to_do! {
    fmi2EnterInitializationMode;
    fmi2Terminate;
}

/// Entry points of a variable type this FMU does not have: an empty list is fine, any variable
/// is an error that says so.
macro_rules! no_variables {
    ($($name:ident($value:ty) => $kind:literal;)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: *mut c_void,
            _vr: *const c_uint,
            n: usize,
            _value: $value,
        ) -> Status {
            unsafe {
                with(c, |comp| {
                    comp.result(if n == 0 {
                        Ok(())
                    } else {
                        Err(concat!("this FMU has no ", $kind, " variables").into())
                    })
                })
            }
        }
    )*};
}

no_variables! {
    fmi2GetBoolean(*mut c_int) => "Boolean";
    fmi2GetString(*mut *const c_char) => "String";
    fmi2SetBoolean(*const c_int) => "Boolean";
    fmi2SetString(*const *const c_char) => "String";
}

/// Entry points of capabilities this FMU does not declare: an error that says which flag of
/// the model description declines it, whatever the arguments.
macro_rules! declined {
    ($($name:ident($($arg:ident: $ty:ty),*) => $why:expr;)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: *mut c_void, $($arg: $ty),*) -> Status {
            unsafe { with(c, |comp| comp.result(Err($why.into()))) }
        }
    )*};
}

const NO_SERIALISING: &str =
    "serialising the FMU state is not supported (canSerializeFMUstate = false)";

declined! {
    fmi2SerializedFMUstateSize(_s: *mut c_void, _size: *mut usize) => NO_SERIALISING;
    fmi2SerializeFMUstate(_s: *mut c_void, _b: *mut c_char, _n: usize) => NO_SERIALISING;
    fmi2DeSerializeFMUstate(_b: *const c_char, _n: usize, _s: *mut *mut c_void) => NO_SERIALISING;
    fmi2GetDirectionalDerivative(
        _u: *const c_uint, _nu: usize, _k: *const c_uint, _nk: usize, _dk: *const c_double,
        _du: *mut c_double
    ) => "directional derivatives are not provided (providesDirectionalDerivative = false)";
    fmi2SetRealInputDerivatives(
        _vr: *const c_uint, _n: usize, _o: *const c_int, _v: *const c_double
    ) => "the inputs are discrete valve states: no input derivatives";
    fmi2GetRealOutputDerivatives(
        _vr: *const c_uint, _n: usize, _o: *const c_int, _v: *mut c_double
    ) => "output derivatives are not provided (maxOutputDerivativeOrder = 0)";
    fmi2CancelStep() => "steps run to completion: nothing to cancel";
    fmi2GetIntegerStatus(_kind: c_int, _value: *mut c_int) => "fmi2GetIntegerStatus: no integer status";
    fmi2GetStringStatus(_kind: c_int, _value: *mut *const c_char) => "fmi2GetStringStatus: no pending status";
}

/// The setters: each value reference in turn, stopping at the first the instance refuses
/// (a fixed parameter after initialisation, an unknown reference, a value out of range).
macro_rules! setters {
    ($($name:ident($value:ty) => $method:ident;)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: *mut c_void,
            vr: *const c_uint,
            n: usize,
            value: *const $value,
        ) -> Status {
            unsafe {
                with(c, |comp| {
                    let (vr, v) = (slice(vr, n), slice(value, n));
                    let r = vr
                        .iter()
                        .zip(v)
                        .try_for_each(|(r, x)| comp.instance.$method(*r, *x));
                    comp.result(r)
                })
            }
        }
    )*};
}

setters! {
    fmi2SetReal(c_double) => set_real;
    fmi2SetInteger(c_int) => set_integer;
}
