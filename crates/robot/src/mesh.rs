//! Mesh files through mesh-loader (STL, COLLADA, OBJ), each file read once.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::Point3;

use crate::TriangleMesh;

/// Loads mesh files, remembering each result so that a file named by several
/// visual and collision elements is read once and shared.
#[derive(Default)]
pub(crate) struct MeshCache {
    loaded: HashMap<PathBuf, Result<Arc<TriangleMesh>, String>>,
}

impl MeshCache {
    pub(crate) fn load(&mut self, path: &Path) -> Result<Arc<TriangleMesh>, String> {
        self.loaded
            .entry(path.to_path_buf())
            .or_insert_with(|| load_mesh(path).map(Arc::new))
            .clone()
    }
}

/// Largest mesh file loaded, in bytes (256 MiB): a link's mesh for a robot
/// arm is a few megabytes, and the loader holds the whole file in memory.
pub const MAX_MESH_FILE_BYTES: u64 = 256 << 20;

/// All sub-meshes of the file merged into one triangle list.
fn load_mesh(path: &Path) -> Result<TriangleMesh, String> {
    let bytes = std::fs::metadata(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?
        .len();
    if bytes > MAX_MESH_FILE_BYTES {
        return Err(format!(
            "{} is {bytes} bytes, over the limit of {MAX_MESH_FILE_BYTES} bytes ({} MiB) on a mesh file; simplify the mesh (decimate it, e.g. in MeshLab or Blender)",
            path.display(),
            MAX_MESH_FILE_BYTES >> 20
        ));
    }
    let scene = mesh_loader::Loader::default()
        .merge_meshes(true)
        .load(path)
        .map_err(|e| format!("cannot load {}: {e}", path.display()))?;
    let Some(mesh) = scene.meshes.into_iter().next() else {
        return Err(format!("{} contains no mesh", path.display()));
    };
    if mesh.faces.is_empty() {
        return Err(format!("{} contains no triangles", path.display()));
    }
    let vertices: Vec<Point3<f64>> = mesh
        .vertices
        .iter()
        .map(|v| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64))
        .collect();
    if let Some(bad) = vertices
        .iter()
        .position(|v| !v.coords.iter().all(|c| c.is_finite()))
    {
        return Err(format!("{}: vertex {bad} is not finite", path.display()));
    }
    let count = vertices.len();
    if let Some(face) = mesh
        .faces
        .iter()
        .position(|f| f.iter().any(|&i| i as usize >= count))
    {
        return Err(format!(
            "{}: triangle {face} indexes a vertex beyond the {count} vertices",
            path.display()
        ));
    }
    Ok(TriangleMesh {
        vertices,
        indices: mesh.faces,
    })
}
