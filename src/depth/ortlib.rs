//! Finding and loading `libonnxruntime` (ort's `load-dynamic`): an explicit path, then
//! `ORT_DYLIB_PATH`, then the Python `onnxruntime` package on the machine.

use super::DepthError;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn lib_in_capi(pkg_dir: &Path) -> Option<PathBuf> {
    let capi = pkg_dir.join("capi");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&capi)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.starts_with("libonnxruntime.so")
                    || n == "libonnxruntime.dylib"
                    || n == "onnxruntime.dll"
            })
        })
        .collect();
    found.sort();
    found.pop()
}

/// Ask a Python interpreter where its `onnxruntime` package lives.
fn from_python(python: &str) -> Option<PathBuf> {
    let out = std::process::Command::new(python)
        .args([
            "-c",
            "import onnxruntime, os; print(os.path.dirname(onnxruntime.__file__))",
        ])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let dir = String::from_utf8(out.stdout).ok()?;
    lib_in_capi(Path::new(dir.trim()))
}

/// `site-packages` folders to glob when no interpreter answers.
fn site_packages_roots() -> Vec<PathBuf> {
    let mut roots = vec![
        PathBuf::from(".venv/lib"),
        PathBuf::from("/usr/lib"),
        PathBuf::from("/usr/local/lib"),
    ];
    if let Some(h) = std::env::var_os("HOME") {
        roots.push(PathBuf::from(h).join(".local/lib"));
    }
    if let Some(v) = std::env::var_os("VIRTUAL_ENV") {
        roots.insert(0, PathBuf::from(v).join("lib"));
    }
    let mut out = Vec::new();
    for r in roots {
        let Ok(rd) = std::fs::read_dir(&r) else {
            continue;
        };
        for e in rd.flatten() {
            let name = e.file_name();
            if name.to_string_lossy().starts_with("python3") {
                for sub in ["site-packages", "dist-packages"] {
                    out.push(e.path().join(sub).join("onnxruntime"));
                }
            }
        }
    }
    out
}

/// Locate `libonnxruntime`: `explicit`, then `ORT_DYLIB_PATH`, then the Python
/// `onnxruntime` package (`$SNOWKEY_PYTHON`, `python3`, `python`), then a glob of common
/// `site-packages` folders. The error lists what was tried and how to install it.
pub fn find_onnxruntime(explicit: Option<&Path>) -> Result<PathBuf, DepthError> {
    let mut tried = Vec::new();
    if let Some(p) = explicit {
        if p.is_file() {
            return Ok(p.to_path_buf());
        }
        tried.push(format!("{} (given, not a file)", p.display()));
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        let p = PathBuf::from(p);
        if p.is_file() {
            return Ok(p);
        }
        tried.push(format!("ORT_DYLIB_PATH={} (not a file)", p.display()));
    } else {
        tried.push("ORT_DYLIB_PATH (unset)".into());
    }
    let mut pythons: Vec<String> = std::env::var("SNOWKEY_PYTHON").ok().into_iter().collect();
    pythons.extend(["python3".to_string(), "python".to_string()]);
    for py in &pythons {
        if let Some(p) = from_python(py) {
            return Ok(p);
        }
        tried.push(format!("`{py} -c 'import onnxruntime'`"));
    }
    for dir in site_packages_roots() {
        if let Some(p) = lib_in_capi(&dir) {
            return Ok(p);
        }
    }
    tried.push(
        "site-packages/onnxruntime/capi under .venv, /usr/lib, /usr/local/lib, ~/.local/lib".into(),
    );
    Err(DepthError::OrtNotFound {
        tried: tried.join("; "),
    })
}

static ENV: OnceLock<Result<(PathBuf, ort::environment::Environment), String>> = OnceLock::new();

/// The process-wide ONNX Runtime environment, loading the library on first use. The
/// library can be loaded only once per process: later calls reuse it.
pub(crate) fn environment(
    explicit: Option<&Path>,
) -> Result<&'static ort::environment::Environment, DepthError> {
    let path = match ENV.get() {
        Some(_) => PathBuf::new(),
        None => find_onnxruntime(explicit)?,
    };
    let r = ENV.get_or_init(|| {
        let b = ort::init_from(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let env = b
            .with_name("snowkey")
            .build()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok((path.clone(), env))
    });
    match r {
        Ok((_, env)) => Ok(env),
        Err(message) => Err(DepthError::OrtLoad {
            path: path.clone(),
            message: message.clone(),
        }),
    }
}
