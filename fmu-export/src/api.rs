//! The FMI 2.0 co-simulation C API over [`crate::model`]. Every function checks its component
//! pointer and its arrays before use, never unwinds across the boundary (nothing here panics on
//! what a master passes: a bad reference or phase is fmi2Error, logged through the master's
//! logger), and frees what it allocated in fmi2FreeInstance. Functions of FMI 2.0 this FMU does
//! not offer (FMU state, derivatives) return fmi2Error, as the model description says.

#![allow(clippy::missing_safety_doc, non_snake_case)]

use crate::model::{self, ControllerModel, PlantModel, What};
use std::ffi::{c_char, c_int, c_void, CStr, CString};

pub type Status = c_int;
pub const OK: Status = 0;
pub const WARNING: Status = 1;
pub const ERROR: Status = 3;
pub const FATAL: Status = 4;

type Logger = unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...);

/// fmi2CallbackFunctions.
#[repr(C)]
pub struct Callbacks {
    pub logger: Option<Logger>,
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    pub component_environment: *mut c_void,
}

// boxed: one instance per FMU, allocated once at fmi2Instantiate
enum Model {
    Plant(Box<PlantModel>),
    Controller(Box<ControllerModel>),
}

#[derive(PartialEq, Eq, Clone, Copy)]
enum Phase {
    Instantiated,
    Initialising,
    Stepping,
    Terminated,
}

pub struct Instance {
    model: Model,
    phase: Phase,
    name: CString,
    logger: Option<Logger>,
    env: *mut c_void,
    t0_s: f64,
}

/// A message through the master's logger (none given: nothing).
fn log_with(logger: Option<Logger>, env: *mut c_void, name: &CStr, status: Status, msg: &str) {
    if let Some(l) = logger {
        let text = CString::new(msg.replace('\0', " ")).unwrap_or_default();
        // SAFETY: the master's logger, with its own environment, a "%s" format and one
        // NUL-terminated string argument, as FMI 2.0 prescribes.
        unsafe { l(env, name.as_ptr(), status, c"logStatusError".as_ptr(), c"%s".as_ptr(), text.as_ptr()) };
    }
}

impl Instance {
    fn log(&self, status: Status, msg: &str) {
        log_with(self.logger, self.env, &self.name, status, msg);
    }
    fn refuse(&self, msg: &str) -> Status {
        self.log(ERROR, msg);
        ERROR
    }
}

/// The instance behind `c`, or None for a null pointer.
unsafe fn inst<'a>(c: *mut c_void) -> Option<&'a mut Instance> {
    // SAFETY: a non-null component is one fmi2Instantiate returned (FMI 2.0: the master passes
    // it back unchanged and never after fmi2FreeInstance).
    unsafe { (c as *mut Instance).as_mut() }
}

unsafe fn text<'a>(p: *const c_char) -> Option<&'a str> {
    // SAFETY: a non-null string from the master is NUL-terminated (FMI 2.0).
    (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_str().ok()).flatten()
}

/// The resources folder from the master's URI (`file:///…/resources`, `file:/…`), %XX decoded.
pub fn resource_dir(uri: &str) -> Option<std::path::PathBuf> {
    let path = uri.strip_prefix("file://").or_else(|| uri.strip_prefix("file:"))?;
    let path = path.strip_prefix("localhost").unwrap_or(path);
    let bytes = path.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            let hex = std::str::from_utf8(&bytes[i + 1..i + 3]).ok().and_then(|h| u8::from_str_radix(h, 16).ok());
            if let Some(b) = hex {
                out.push(b);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    Some(std::path::PathBuf::from(String::from_utf8(out).ok()?))
}

/// The model an FMU's resources describe: wmr.toml and scenario.toml.
pub fn load(dir: &std::path::Path) -> Result<(What, [f64; 2], common::scenario::Scenario), String> {
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).map_err(|e| format!("{}: {e}", dir.join(f).display()));
    let (what, brake) = model::what_and_brake(&read("wmr.toml")?)?;
    let file = dir.join("scenario.toml").display().to_string();
    let scn = common::scenario::Scenario::from_toml(&read("scenario.toml")?, &file).map_err(|e| e.to_string())?;
    Ok((what, brake, scn))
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
    name: *const c_char,
    fmu_type: c_int,
    _guid: *const c_char,
    resources: *const c_char,
    callbacks: *const Callbacks,
    _visible: c_int,
    _logging_on: c_int,
) -> *mut c_void {
    // SAFETY: the master's callbacks struct, read once (FMI 2.0: valid for the call).
    let cb = unsafe { callbacks.as_ref() };
    let logger = cb.and_then(|c| c.logger);
    let env = cb.map_or(std::ptr::null_mut(), |c| c.component_environment);
    let name = CString::new(unsafe { text(name) }.unwrap_or("wmr")).unwrap_or_default();
    let fail = |msg: String| {
        log_with(logger, env, &name, ERROR, &msg);
        std::ptr::null_mut()
    };
    if fmu_type != 1 {
        return fail("this FMU is co-simulation only (fmi2CoSimulation)".into());
    }
    let Some(dir) = unsafe { text(resources) }.and_then(resource_dir) else {
        return fail("no resource location (file:// URI) given".into());
    };
    let (what, brake, scn) = match load(&dir) {
        Ok(x) => x,
        Err(e) => return fail(e),
    };
    let model = match what {
        What::Plant => Model::Plant(Box::new(PlantModel::new(scn, brake))),
        What::Controller(k) => Model::Controller(Box::new(ControllerModel::new(&scn, k))),
    };
    Box::into_raw(Box::new(Instance { model, phase: Phase::Instantiated, name, logger, env, t0_s: 0.0 })) as *mut c_void
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        // SAFETY: the box fmi2Instantiate made; FMI 2.0 frees each component once.
        drop(unsafe { Box::from_raw(c as *mut Instance) });
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    _on: c_int,
    _n: usize,
    _cats: *const *const c_char,
) -> Status {
    if unsafe { inst(c) }.is_some() {
        OK
    } else {
        ERROR
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _tol_defined: c_int,
    _tol: f64,
    start: f64,
    _stop_defined: c_int,
    _stop: f64,
) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    if !start.is_finite() {
        return i.refuse(&format!("start time {start}: not finite"));
    }
    i.t0_s = start;
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    if i.phase != Phase::Instantiated {
        return i.refuse("fmi2EnterInitializationMode: not just instantiated");
    }
    i.phase = Phase::Initialising;
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    if i.phase != Phase::Initialising {
        return i.refuse("fmi2ExitInitializationMode: not initialising");
    }
    match &mut i.model {
        Model::Plant(p) => p.start(i.t0_s),
        Model::Controller(k) => k.start(i.t0_s),
    }
    i.phase = Phase::Stepping;
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    i.phase = Phase::Terminated;
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    i.phase = Phase::Instantiated;
    OK
}

/// `n` elements at `p` (an empty slice for n = 0, whatever p is); None for a null p with n > 0.
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        return Some(&[]);
    }
    // SAFETY: the master's array of n elements (FMI 2.0).
    (!p.is_null()).then(|| unsafe { std::slice::from_raw_parts(p, n) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(c: *mut c_void, vr: *const u32, n: usize, value: *mut f64) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    let Some(vrs) = (unsafe { slice(vr, n) }) else { return i.refuse("fmi2GetReal: null array") };
    if n > 0 && value.is_null() {
        return i.refuse("fmi2GetReal: null value array");
    }
    for (k, r) in vrs.iter().enumerate() {
        let got = match &mut i.model {
            Model::Plant(p) => p.get(*r),
            Model::Controller(m) => m.get(*r),
        };
        match got {
            // SAFETY: k < n, the master's value array of n elements.
            Ok(v) => unsafe { *value.add(k) = v },
            Err(e) => return i.refuse(&e),
        }
    }
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(c: *mut c_void, vr: *const u32, n: usize, value: *const f64) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    let (Some(vrs), Some(vals)) = (unsafe { slice(vr, n) }, unsafe { slice(value, n) }) else {
        return i.refuse("fmi2SetReal: null array");
    };
    for (r, v) in vrs.iter().zip(vals) {
        if !v.is_finite() {
            return i.refuse(&format!("fmi2SetReal: value reference {r} set to {v}: not finite"));
        }
        let is_param = matches!(i.model, Model::Plant(_)) && (30..=32).contains(r);
        if is_param && i.phase == Phase::Stepping {
            return i.refuse(&format!("value reference {r} is a fixed parameter: set it before initialisation ends"));
        }
        let done = match &mut i.model {
            Model::Plant(p) => p.set(*r, *v),
            Model::Controller(m) => m.set(*r, *v),
        };
        if let Err(e) = done {
            return i.refuse(&e);
        }
    }
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: *mut c_void, t: f64, h: f64, _no_prior: c_int) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    if i.phase != Phase::Stepping {
        return i.refuse("fmi2DoStep: not initialised (or terminated)");
    }
    let done = match &mut i.model {
        Model::Plant(p) => p.step(t, h),
        Model::Controller(m) => m.step(t, h),
    };
    match done {
        Ok(()) => OK,
        Err(e) => i.refuse(&e),
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: *mut c_void) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    i.refuse("fmi2CancelStep: doStep never returns pending here")
}

macro_rules! unsupported {
    ($($name:ident($($arg:ident: $ty:ty),*);)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: *mut c_void, $($arg: $ty),*) -> Status {
            $(let _ = $arg;)*
            match unsafe { inst(c) } {
                Some(i) => i.refuse(concat!(stringify!($name), ": not offered by this FMU (see its model description)")),
                None => ERROR,
            }
        }
    )*};
}

unsupported! {
    fmi2GetInteger(vr: *const u32, n: usize, v: *mut c_int);
    fmi2GetBoolean(vr: *const u32, n: usize, v: *mut c_int);
    fmi2GetString(vr: *const u32, n: usize, v: *mut *const c_char);
    fmi2SetInteger(vr: *const u32, n: usize, v: *const c_int);
    fmi2SetBoolean(vr: *const u32, n: usize, v: *const c_int);
    fmi2SetString(vr: *const u32, n: usize, v: *const *const c_char);
    fmi2GetFMUstate(s: *mut *mut c_void);
    fmi2SetFMUstate(s: *mut c_void);
    fmi2FreeFMUstate(s: *mut *mut c_void);
    fmi2SerializedFMUstateSize(s: *mut c_void, size: *mut usize);
    fmi2SerializeFMUstate(s: *mut c_void, b: *mut u8, size: usize);
    fmi2DeSerializeFMUstate(b: *const u8, size: usize, s: *mut *mut c_void);
    fmi2GetDirectionalDerivative(u: *const u32, nu: usize, k: *const u32, nk: usize, dk: *const f64, du: *mut f64);
    fmi2SetRealInputDerivatives(vr: *const u32, n: usize, order: *const c_int, v: *const f64);
    fmi2GetRealOutputDerivatives(vr: *const u32, n: usize, order: *const c_int, v: *mut f64);
    fmi2GetRealStatus(kind: c_int, v: *mut f64);
    fmi2GetIntegerStatus(kind: c_int, v: *mut c_int);
    fmi2GetBooleanStatus(kind: c_int, v: *mut c_int);
    fmi2GetStringStatus(kind: c_int, v: *mut *const c_char);
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: *mut c_void, _kind: c_int, value: *mut Status) -> Status {
    let Some(i) = (unsafe { inst(c) }) else { return ERROR };
    if value.is_null() {
        return i.refuse("fmi2GetStatus: null value");
    }
    // SAFETY: non-null: the master's one Status.
    unsafe { *value = OK };
    OK
}

/// (the statuses not used above, named so the header's numbering stays in view)
pub const _STATUSES: [Status; 2] = [WARNING, FATAL];
