//! ONNX Runtime: finding and loading the shared library once per process, and building sessions.
//!
//! `ort` is built with `load-dynamic`: the library is opened at run time. If ort is left to find
//! it on its own it panics when the library is missing, so the path is resolved and checked here
//! first and a missing library is an ordinary error with a hint.

use std::env;
use std::ffi::CStr;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::{GraphOptimizationLevel, SessionBuilder};
use ort::value::{TensorElementType, ValueType};

use super::PerceiveError;

/// The library's file name on this platform (`libonnxruntime.so` on Linux).
const LIBRARY_NAME: &str = if cfg!(target_os = "windows") {
    "onnxruntime.dll"
} else if cfg!(target_os = "macos") {
    "libonnxruntime.dylib"
} else {
    "libonnxruntime.so"
};

/// Variables consulted, in this order, when no `--ort-lib` is given.
pub const LIBRARY_VARIABLES: [&str; 2] = ["MOCAP_ORT_LIB", "ORT_DYLIB_PATH"];

const CUDA_PROVIDER: &str = "CUDAExecutionProvider";

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Device {
    #[default]
    Cpu,
    /// CUDA when the loaded library has its execution provider; otherwise CPU with a warning.
    Gpu,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct RuntimeOptions {
    /// The library file (or a directory holding it); overrides the variables and the defaults.
    pub ort_lib: Option<PathBuf>,
    pub device: Device,
    /// Threads inside one operator; `None` = ONNX Runtime's default (one per physical core).
    pub intra_threads: Option<usize>,
}

/// What was loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct RuntimeInfo {
    pub library: PathBuf,
    /// How the path was found (`--ort-lib`, a variable's name, or `default`).
    pub found_by: String,
    /// ONNX Runtime's version, e.g. `1.32.0`.
    pub version: String,
    /// Execution providers compiled into the library, e.g. `CPUExecutionProvider`.
    pub providers: Vec<String>,
}

impl RuntimeInfo {
    pub fn has_cuda(&self) -> bool {
        self.providers.iter().any(|p| p == CUDA_PROVIDER)
    }
}

struct Runtime {
    info: RuntimeInfo,
    environment: Environment,
}

static RUNTIME: OnceLock<Runtime> = OnceLock::new();

/// Resolves and loads the library (once per process; later calls return the first result, and
/// say so in the log when they asked for another path).
pub fn init_runtime(options: &RuntimeOptions) -> Result<RuntimeInfo, PerceiveError> {
    if let Some(runtime) = RUNTIME.get() {
        if let Some(asked) = &options.ort_lib
            && resolve_candidate(asked).ok().as_deref() != Some(runtime.info.library.as_path())
        {
            log::warn!(
                "ONNX Runtime is already loaded from {}; {} is ignored (one library per process)",
                runtime.info.library.display(),
                asked.display()
            );
        }
        return Ok(runtime.info.clone());
    }
    let (library, found_by) = resolve_library(options.ort_lib.as_deref())?;
    let builder = ort::init_from(&library).map_err(|e| {
        PerceiveError::runtime(format!("cannot load {} (found by {found_by}): {e}", library.display()))
    })?;
    let environment = builder
        .with_name("mocap")
        .build()
        .map_err(|e| PerceiveError::runtime(format!("cannot create the environment: {e}")))?;
    let info =
        RuntimeInfo { library, found_by, version: library_version(), providers: available_providers()? };
    log::info!(
        "ONNX Runtime {} from {} ({}); providers: {}",
        info.version,
        info.library.display(),
        info.found_by,
        info.providers.join(", ")
    );
    // Another thread may have won the race; both loaded the same process-wide library.
    let runtime = RUNTIME.get_or_init(|| Runtime { info, environment });
    Ok(runtime.info.clone())
}

/// The path the library will be loaded from, without loading it: `explicit`, then the variables,
/// then `.local/onnxruntime/` in the repository this was built from, or next to (or above) the
/// running binary.
pub fn resolve_library(explicit: Option<&Path>) -> Result<(PathBuf, String), PerceiveError> {
    if let Some(path) = explicit {
        return resolve_candidate(path)
            .map(|p| (p, "--ort-lib".to_owned()))
            .map_err(|reason| PerceiveError::runtime(format!("--ort-lib {}: {reason}", path.display())));
    }
    for variable in LIBRARY_VARIABLES {
        if let Some(value) = env::var_os(variable).filter(|v| !v.is_empty()) {
            let path = PathBuf::from(value);
            return resolve_candidate(&path).map(|p| (p, variable.to_owned())).map_err(|reason| {
                PerceiveError::runtime(format!("{variable}={}: {reason}", path.display()))
            });
        }
    }
    let mut searched = Vec::new();
    for dir in default_dirs() {
        let candidate = dir.join(LIBRARY_NAME);
        if candidate.is_file() {
            return Ok((candidate, "default".to_owned()));
        }
        searched.push(candidate.display().to_string());
    }
    Err(PerceiveError::runtime(format!(
        "no {LIBRARY_NAME} found: neither --ort-lib nor {} is set, and none of these exists: {}",
        LIBRARY_VARIABLES.join(" / "),
        searched.join(", ")
    )))
}

fn resolve_candidate(path: &Path) -> Result<PathBuf, String> {
    let file = if path.is_dir() { path.join(LIBRARY_NAME) } else { path.to_owned() };
    if file.is_file() {
        // Absolute, so ort does not reinterpret it relative to the executable.
        Ok(file.canonicalize().unwrap_or(file))
    } else if path.is_dir() {
        Err(format!("the directory holds no {LIBRARY_NAME}"))
    } else {
        Err("no such file".to_owned())
    }
}

fn default_dirs() -> Vec<PathBuf> {
    let local = |root: &Path| root.join(".local").join("onnxruntime");
    let mut dirs = vec![local(Path::new(env!("CARGO_MANIFEST_DIR")))];
    if let Ok(exe) = env::current_exe()
        && let Some(exe_dir) = exe.parent()
    {
        dirs.push(exe_dir.to_owned());
        // target/release/mocap -> the repository root is two levels up.
        dirs.extend(exe_dir.ancestors().take(4).map(local));
    }
    dirs.dedup();
    dirs
}

/// The version from the build-info string (`git-branch=rel-1.32.0, ...`); ort exposes no
/// version getter once the library is loaded dynamically.
fn library_version() -> String {
    let info = ort::info();
    info.split("rel-")
        .nth(1)
        .and_then(|rest| rest.split([',', ' ']).next())
        .map_or_else(|| info.to_owned(), str::to_owned)
}

/// The execution providers compiled into the loaded library.
fn available_providers() -> Result<Vec<String>, PerceiveError> {
    let api = ort::api();
    let mut names: *mut *mut std::ffi::c_char = std::ptr::null_mut();
    let mut count: std::ffi::c_int = 0;
    // SAFETY: plain C API call with out-pointers; the array is released below.
    let status = unsafe { (api.GetAvailableProviders)(&mut names, &mut count) };
    check_status(status).map_err(|e| PerceiveError::runtime(format!("cannot list providers: {e}")))?;
    let providers = (0..usize::try_from(count).unwrap_or(0))
        // SAFETY: `names` holds `count` NUL-terminated strings.
        .map(|i| unsafe { CStr::from_ptr(*names.add(i)) }.to_string_lossy().into_owned())
        .collect();
    // SAFETY: releasing what GetAvailableProviders allocated, once.
    let _ = check_status(unsafe { (api.ReleaseAvailableProviders)(names, count) });
    Ok(providers)
}

fn check_status(status: ort::sys::OrtStatusPtr) -> Result<(), String> {
    if status.0.is_null() {
        return Ok(());
    }
    let api = ort::api();
    // SAFETY: a non-null status owns its message until released.
    let message = unsafe { CStr::from_ptr((api.GetErrorMessage)(status.0)) }.to_string_lossy().into_owned();
    unsafe { (api.ReleaseStatus)(status.0) };
    Err(message)
}

/// Appends the CUDA execution provider with default options. ort's own `ep::CUDA` needs its
/// `cuda` feature; the C API call it wraps is all that is needed here.
fn append_cuda(builder: &mut SessionBuilder) -> Result<(), String> {
    use ort::AsPointer;
    let api = ort::api();
    let mut cuda_options: *mut ort::sys::OrtCUDAProviderOptionsV2 = std::ptr::null_mut();
    // SAFETY: C API calls on a live session-options object; the options struct is released after
    // being copied into the session options.
    unsafe {
        check_status((api.CreateCUDAProviderOptions)(&mut cuda_options))?;
        let result = check_status((api.SessionOptionsAppendExecutionProvider_CUDA_V2)(
            builder.ptr_mut(),
            cuda_options,
        ));
        (api.ReleaseCUDAProviderOptions)(cuda_options);
        result
    }
}

/// One input or output as the model file declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorInfo {
    pub name: String,
    /// `None` for non-tensor values (sequences, maps).
    pub dtype: Option<TensorElementType>,
    /// -1 = dynamic.
    pub shape: Vec<i64>,
}

impl TensorInfo {
    fn from_outlet(name: &str, value: &ValueType) -> Self {
        match value {
            ValueType::Tensor { ty, shape, .. } => {
                Self { name: name.to_owned(), dtype: Some(*ty), shape: shape.to_vec() }
            }
            _ => Self { name: name.to_owned(), dtype: None, shape: Vec::new() },
        }
    }

    pub fn describe(&self) -> String {
        let dims: Vec<String> =
            self.shape.iter().map(|&d| if d < 0 { "?".to_owned() } else { d.to_string() }).collect();
        let dtype = self.dtype.map_or_else(|| "non-tensor".to_owned(), |t| format!("{t:?}").to_lowercase());
        format!("{} {dtype}[{}]", self.name, dims.join(","))
    }
}

/// A built session and what it declares.
pub struct LoadedSession {
    pub session: Session,
    pub inputs: Vec<TensorInfo>,
    pub outputs: Vec<TensorInfo>,
    /// The execution provider asked for (`CPU` or `CUDA`).
    pub provider: &'static str,
    pub load_ms: f64,
}

/// Builds a session for `path`; `model` names it in errors (the manifest kind).
pub fn load_session(
    model: &str,
    path: &Path,
    options: &RuntimeOptions,
) -> Result<LoadedSession, PerceiveError> {
    let info = init_runtime(options)?;
    let runtime = RUNTIME.get().ok_or_else(|| PerceiveError::runtime("not initialised"))?;
    if !path.is_file() {
        return Err(PerceiveError::ModelFile {
            model: model.to_owned(),
            path: path.to_owned(),
            reason: "no such file".into(),
        });
    }
    let started = Instant::now();
    let load_error =
        |reason: String| PerceiveError::ModelLoad { model: model.to_owned(), path: path.to_owned(), reason };
    let mut builder = Session::builder(&runtime.environment)
        .and_then(|b| b.with_optimization_level(GraphOptimizationLevel::Level3).map_err(Into::into))
        .map_err(|e| load_error(e.to_string()))?;
    if let Some(threads) = options.intra_threads {
        builder = builder.with_intra_threads(threads.max(1)).map_err(|e| load_error(e.to_string()))?;
    }
    let mut provider = "CPU";
    if options.device == Device::Gpu {
        if !info.has_cuda() {
            log::warn!(
                "model {model}: --device gpu, but this ONNX Runtime ({}) has no CUDA execution provider; \
                 running on the CPU (use the onnxruntime-gpu library for CUDA)",
                info.library.display()
            );
        } else if let Err(e) = append_cuda(&mut builder) {
            log::warn!("model {model}: the CUDA execution provider failed ({e}); running on the CPU");
        } else {
            provider = "CUDA";
        }
    }
    let session = builder.commit_from_file(path).map_err(|e| load_error(e.to_string()))?;
    let inputs = session.inputs().iter().map(|o| TensorInfo::from_outlet(o.name(), o.dtype())).collect();
    let outputs = session.outputs().iter().map(|o| TensorInfo::from_outlet(o.name(), o.dtype())).collect();
    Ok(LoadedSession { session, inputs, outputs, provider, load_ms: started.elapsed().as_secs_f64() * 1e3 })
}
