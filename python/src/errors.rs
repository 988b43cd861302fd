//! Library errors -> Python exceptions, in one place: files -> `OSError` (its subclass by
//! errno, e.g. `FileNotFoundError`), everything else -> `ValueError`; the message is the
//! one the CLI prints. A panic inside a call becomes `RuntimeError` ([`guarded`]).

use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use snowkey::io::IoError;
use snowkey::pipeline::PipelineError;
use snowkey::recipe::RecipeError;
use std::path::Path;

/// What kind of Python exception an error becomes.
enum Kind<'a> {
    /// An OS error on a file: errno and the file.
    Os(&'a std::io::Error, Option<&'a Path>),
    /// A file that cannot be read as what it should be (corrupt, unsupported).
    File,
    /// Bad arguments, bad recipe, bad data.
    Value,
}

fn io_kind(e: &IoError) -> Kind<'_> {
    match e {
        IoError::Os { path, source } => Kind::Os(source, Some(path)),
        IoError::Hdf5 { .. }
        | IoError::Format { .. }
        | IoError::Corrupt { .. }
        | IoError::Unsupported { .. } => Kind::File,
        IoError::Events { .. } => Kind::Value,
    }
}

fn recipe_kind(e: &RecipeError) -> Kind<'_> {
    match e {
        RecipeError::Read { path, source } => Kind::Os(source, Some(path)),
        RecipeError::Input { .. } => Kind::File,
        _ => Kind::Value,
    }
}

fn dataset_kind(e: &snowkey::dataset::DatasetError) -> Kind<'_> {
    use snowkey::dataset::DatasetError as D;
    match e {
        D::Io { path, source } => Kind::Os(source, Some(path)),
        D::Missing { .. } | D::Invalid { .. } => Kind::File,
        D::Events(e) => io_kind(e),
    }
}

fn pipeline_kind(e: &PipelineError) -> Kind<'_> {
    match e {
        PipelineError::Io { path, source } => Kind::Os(source, Some(path)),
        PipelineError::Output { .. } => Kind::File,
        PipelineError::Recipe(e) => recipe_kind(e),
        PipelineError::InputIo(e) => io_kind(e),
        PipelineError::Dataset(e) => dataset_kind(e),
        other => chain_kind(other),
    }
}

/// Errors of other modules: an `std::io::Error` anywhere in the chain makes it an OS error.
fn chain_kind<'a>(e: &'a (dyn std::error::Error + 'static)) -> Kind<'a> {
    let mut cur: Option<&'a (dyn std::error::Error + 'static)> = Some(e);
    while let Some(c) = cur {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            return Kind::Os(io, None);
        }
        if let Some(io) = c.downcast_ref::<IoError>() {
            return io_kind(io);
        }
        cur = c.source();
    }
    Kind::Value
}

fn to_pyerr(kind: Kind<'_>, message: String) -> PyErr {
    match kind {
        Kind::Os(io, path) => {
            let errno = io.raw_os_error();
            let err = match errno {
                Some(n) => PyOSError::new_err((n, message)),
                None => PyOSError::new_err(message),
            };
            if let Some(p) = path {
                Python::attach(|py| {
                    let _ = err
                        .value(py)
                        .setattr("filename", p.to_string_lossy().into_owned());
                });
            }
            err
        }
        Kind::File => PyOSError::new_err(message),
        Kind::Value => PyValueError::new_err(message),
    }
}

/// A library error on its way to Python (the orphan rule forbids `From<X> for PyErr`).
pub struct Error(PyErr);

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        e.0
    }
}

impl From<PyErr> for Error {
    fn from(e: PyErr) -> Self {
        Error(e)
    }
}

impl From<PipelineError> for Error {
    fn from(e: PipelineError) -> Self {
        Error(to_pyerr(pipeline_kind(&e), e.to_string()))
    }
}

impl From<IoError> for Error {
    fn from(e: IoError) -> Self {
        Error(to_pyerr(io_kind(&e), e.to_string()))
    }
}

impl From<RecipeError> for Error {
    fn from(e: RecipeError) -> Self {
        Error(to_pyerr(recipe_kind(&e), e.to_string()))
    }
}

macro_rules! value_errors {
    ($($t:ty),*) => {$(
        impl From<$t> for Error {
            fn from(e: $t) -> Self {
                Error(to_pyerr(chain_kind(&e), e.to_string()))
            }
        }
    )*};
}
value_errors!(
    snowkey::composite::CompositeError,
    snowkey::render::RenderError,
    snowkey::augment::AugmentError,
    snowkey::events::EventsError,
    snowkey::calib::CalibError,
    snowkey::dataset::DatasetError
);

/// A `ValueError` naming an argument.
pub fn value(msg: impl Into<String>) -> Error {
    Error(PyValueError::new_err(msg.into()))
}

pub type Result<T> = std::result::Result<T, Error>;

/// Run `f` with the GIL released; a panic inside becomes `RuntimeError` instead of
/// crossing into Python as `PanicException`.
pub fn guarded<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> Result<T> + Send,
{
    let r = py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)));
    match r {
        Ok(v) => v.map_err(PyErr::from),
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!(
                "internal error in snowkey (please report it): {msg}"
            )))
        }
    }
}
