//! Events as numpy structured arrays: `x` u16, `y` u16, `t` i64 (µs), `p` u8 and, where
//! the compositor produced them, `label` u8. Every field is aligned (item size 16), so
//! field views (`ev["t"]`) are ordinary aligned numpy arrays.

use numpy::ndarray::ArrayView1;
use numpy::{Element, PyArray1, PyArrayDescr, PyArrayDescrMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use snowkey::events::Events;

/// One event without a label (the layout of `snowkey.EVENT_DTYPE`).
#[repr(C)]
#[derive(Clone, Copy)]
pub struct Event {
    pub x: u16,
    pub y: u16,
    pub p: u8,
    pad: [u8; 3],
    pub t: i64,
}

/// One event with its label (the layout of `snowkey.LABELLED_EVENT_DTYPE`).
#[repr(C)]
#[derive(Clone, Copy)]
pub struct LabelledEvent {
    pub x: u16,
    pub y: u16,
    pub p: u8,
    pub label: u8,
    pad: [u8; 2],
    pub t: i64,
}

fn descr<'py>(py: Python<'py>, with_label: bool) -> PyResult<Bound<'py, PyArrayDescr>> {
    let np = py.import("numpy")?;
    let d = pyo3::types::PyDict::new(py);
    if with_label {
        d.set_item("names", ["x", "y", "t", "p", "label"])?;
        d.set_item("formats", ["<u2", "<u2", "<i8", "u1", "u1"])?;
        d.set_item("offsets", [0, 2, 8, 4, 5])?;
    } else {
        d.set_item("names", ["x", "y", "t", "p"])?;
        d.set_item("formats", ["<u2", "<u2", "<i8", "u1"])?;
        d.set_item("offsets", [0, 2, 8, 4])?;
    }
    d.set_item("itemsize", 16)?;
    Ok(np
        .getattr("dtype")?
        .call1((d,))?
        .cast_into::<PyArrayDescr>()?)
}

static EVENT: PyOnceLock<Py<PyArrayDescr>> = PyOnceLock::new();
static LABELLED: PyOnceLock<Py<PyArrayDescr>> = PyOnceLock::new();

unsafe impl Element for Event {
    const IS_COPY: bool = true;
    fn get_dtype(py: Python<'_>) -> Bound<'_, PyArrayDescr> {
        EVENT
            .get_or_init(py, || {
                let d = descr(py, false).expect("the event dtype is valid");
                assert_eq!(d.itemsize(), std::mem::size_of::<Event>());
                d.unbind()
            })
            .bind(py)
            .clone()
    }
    fn clone_ref(&self, _py: Python<'_>) -> Self {
        *self
    }
}

unsafe impl Element for LabelledEvent {
    const IS_COPY: bool = true;
    fn get_dtype(py: Python<'_>) -> Bound<'_, PyArrayDescr> {
        LABELLED
            .get_or_init(py, || {
                let d = descr(py, true).expect("the event dtype is valid");
                assert_eq!(d.itemsize(), std::mem::size_of::<LabelledEvent>());
                d.unbind()
            })
            .bind(py)
            .clone()
    }
    fn clone_ref(&self, _py: Python<'_>) -> Self {
        *self
    }
}

/// Interleave events (and labels) into the structured layout, in one pass.
pub enum Interleaved {
    Plain(Vec<Event>),
    Labelled(Vec<LabelledEvent>),
}

impl Interleaved {
    pub fn new(ev: &Events, labels: Option<&[u8]>) -> Self {
        let n = ev.len();
        match labels {
            Some(l) => Interleaved::Labelled(
                (0..n)
                    .map(|i| LabelledEvent {
                        x: ev.x[i],
                        y: ev.y[i],
                        p: ev.p[i],
                        label: l[i],
                        pad: [0; 2],
                        t: ev.t[i],
                    })
                    .collect(),
            ),
            None => Interleaved::Plain(
                (0..n)
                    .map(|i| Event {
                        x: ev.x[i],
                        y: ev.y[i],
                        p: ev.p[i],
                        pad: [0; 3],
                        t: ev.t[i],
                    })
                    .collect(),
            ),
        }
    }

    /// The numpy array (the Vec's buffer is handed over, no copy).
    pub fn into_py(self, py: Python<'_>) -> Bound<'_, PyAny> {
        match self {
            Interleaved::Plain(v) => PyArray1::from_vec(py, v).into_any(),
            Interleaved::Labelled(v) => PyArray1::from_vec(py, v).into_any(),
        }
    }
}

/// Events taken from the four field arrays the Python side passes (field views of a
/// structured array, any strides): one copy into the library's columns.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct Columns<'py> {
    pub x: PyReadonlyArray1<'py, u16>,
    pub y: PyReadonlyArray1<'py, u16>,
    pub t: PyReadonlyArray1<'py, i64>,
    pub p: PyReadonlyArray1<'py, u8>,
}

/// Views of the columns, usable with the GIL released.
pub struct Views<'a> {
    x: ArrayView1<'a, u16>,
    y: ArrayView1<'a, u16>,
    t: ArrayView1<'a, i64>,
    p: ArrayView1<'a, u8>,
}

impl Columns<'_> {
    pub fn views(&self) -> Views<'_> {
        Views {
            x: self.x.as_array(),
            y: self.y.as_array(),
            t: self.t.as_array(),
            p: self.p.as_array(),
        }
    }

    pub fn to_events(&self) -> crate::errors::Result<Events> {
        self.views().to_events()
    }
}

impl Views<'_> {
    /// The one copy into the library's columns.
    pub fn to_events(&self) -> crate::errors::Result<Events> {
        Ok(Events::from_arrays(
            self.x.to_vec(),
            self.y.to_vec(),
            self.t.to_vec(),
            self.p.to_vec(),
        )?)
    }
}
