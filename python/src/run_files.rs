//! `Run`'s reader: the run folder's artifacts, typed on the Rust side, as JSON text, and the
//! surface points as bytes for numpy.

use std::path::PathBuf;

use ingrid::pipeline::Run;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use super::{fail, json};

#[pyclass(name = "RunFiles")]
pub struct RunFiles(Run);

/// Little-endian float32 bytes of `values`, three per row.
fn f32_bytes<'py>(py: Python<'py>, rows: &[glam::Vec3]) -> Bound<'py, PyBytes> {
    let bytes: Vec<u8> = rows
        .iter()
        .flat_map(|v| v.to_array())
        .flat_map(f32::to_le_bytes)
        .collect();
    PyBytes::new(py, &bytes)
}

#[pymethods]
impl RunFiles {
    #[new]
    fn new(dir: PathBuf) -> Self {
        Self(Run::at(dir))
    }

    /// The run folder's path.
    fn dir(&self) -> PathBuf {
        self.0.dir().to_path_buf()
    }

    /// Refuses the artifacts `made` when what they were made from changed since.
    fn check(&self, made: Vec<String>) -> PyResult<()> {
        let made: Vec<&str> = made.iter().map(String::as_str).collect();
        self.0.check(&made).map_err(fail)
    }

    fn fit(&self) -> PyResult<String> {
        json(&self.0.fit().map_err(fail)?)
    }

    fn tree(&self) -> PyResult<String> {
        json(&self.tree_of_run()?)
    }

    fn visibility(&self) -> PyResult<String> {
        json(&self.0.visibility_summary().map_err(fail)?)
    }

    fn actions(&self) -> PyResult<String> {
        let tree = self.tree_of_run()?;
        json(&self.0.actions(&tree).map_err(fail)?)
    }

    fn execution(&self) -> PyResult<String> {
        json(&self.0.execution().map_err(fail)?)
    }

    fn instances(&self) -> PyResult<String> {
        let tree = self.tree_of_run()?;
        json(&self.0.instances(&tree).map_err(fail)?)
    }

    fn update(&self) -> PyResult<String> {
        json(&self.0.update_summary().map_err(fail)?)
    }

    fn eval(&self) -> PyResult<String> {
        json(&self.0.eval().map_err(fail)?)
    }

    fn provenance(&self) -> PyResult<String> {
        json(&self.0.provenance().map_err(fail)?)
    }

    /// The surface points: positions and normals (metres, world frame) as little-endian
    /// float32 bytes, three per point.
    fn points<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyBytes>, Bound<'py, PyBytes>)> {
        let p = self.0.points().map_err(fail)?;
        Ok((f32_bytes(py, &p.positions), f32_bytes(py, &p.normals)))
    }
}

impl RunFiles {
    fn tree_of_run(&self) -> PyResult<ingrid::tree::Tree> {
        let points = self.0.points().map_err(fail)?;
        self.0.tree(points.positions.len()).map_err(fail)
    }
}
