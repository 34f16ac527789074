//! `ingrid._ingrid`: the library's stages and the run folder's typed artifacts for Python.
//! Each function calls the same stage function as the command of the same name
//! (`ingrid::pipeline`), without the interpreter's lock, and returns the artifact it wrote as
//! JSON text, which `ingrid/__init__.py` turns into Python objects. Arrays cross as bytes that
//! `ingrid/__init__.py` views as numpy arrays. Errors are `ingrid.IngridError`, with the
//! message the command line prints (the file and the field named).

mod arrays;
mod robot;
mod run_files;
mod stages;

use ingrid::gpu::GpuContext;
use ingrid::pipeline;
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(_ingrid, IngridError, PyException);

/// Any error of the library as an `IngridError`, its causes joined as the CLI prints them.
/// A remedy the library knows is said in Python's words (`run ingrid.fit() first`,
/// `replace it with overwrite=True`).
fn fail(e: impl std::error::Error + 'static) -> PyErr {
    let mut message = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        message.push_str(&format!(": {s}"));
        source = s.source();
    }
    let python = pipeline::Spelling {
        call: |m| format!("ingrid.{}()", m.name()),
        overwrite: "overwrite=True",
        list_adapters: None,
    };
    if let Some(r) = pipeline::remedy_of(&e) {
        message.push_str(&r.suffix(&python));
    }
    IngridError::new_err(message)
}

/// A bad argument, named as Python names it.
fn bad_argument(name: &str, message: impl std::fmt::Display) -> PyErr {
    IngridError::new_err(format!("{name}: {message}"))
}

fn json(value: &impl serde::Serialize) -> PyResult<String> {
    serde_json::to_string(value).map_err(fail)
}

fn gpu() -> PyResult<GpuContext> {
    GpuContext::new_installing_driver().map_err(fail)
}

/// Runs a stage without the interpreter's lock, so that other Python threads (a robot's
/// control loop, a viewer) go on while it works. Ctrl-C is seen once the stage returns.
fn detached<T: Send>(py: Python<'_>, stage: impl FnOnce() -> PyResult<T> + Send) -> PyResult<T> {
    py.detach(stage)
}

#[pymodule]
fn _ingrid(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("IngridError", m.py().get_type::<IngridError>())?;
    stages::add(m)?;
    m.add_function(wrap_pyfunction!(arrays::write_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(robot::arm_points, m)?)?;
    m.add_class::<run_files::RunFiles>()?;
    Ok(())
}
