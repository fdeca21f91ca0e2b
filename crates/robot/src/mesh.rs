//! Mesh files through mesh-loader (STL, COLLADA, OBJ), each file read once,
//! with the loader's per-corner vertices welded back into the file's own.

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
///
/// The sub-meshes are merged here, not by mesh-loader's `merge_meshes`: in
/// 0.1.13 that offsets each sub-mesh's triangles by the previous sub-mesh's
/// last index alone, so from the third sub-mesh on they index the wrong
/// vertices (a UR5 upper arm of five geometries kept 35 262 of its 88 308).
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
        .load(path)
        .map_err(|e| format!("cannot load {}: {e}", path.display()))?;
    let mut welder = Welder::default();
    for (part, mesh) in scene.meshes.iter().enumerate() {
        let part = format!("{}: sub-mesh {part} `{}`", path.display(), mesh.name);
        if let Some(bad) = mesh
            .vertices
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(format!("{part}: vertex {bad} is not finite"));
        }
        let count = mesh.vertices.len();
        if let Some(face) = mesh
            .faces
            .iter()
            .position(|f| f.iter().any(|&i| i as usize >= count))
        {
            return Err(format!(
                "{part}: triangle {face} indexes a vertex beyond its {count} vertices"
            ));
        }
        // A file that gives some corners normals and others none (OBJ allows it)
        // has no normal to tell those corners apart: they weld by position alone.
        let normals = (mesh.normals.len() == count).then_some(&mesh.normals[..]);
        welder.add(&mesh.vertices, normals, &mesh.faces);
    }
    if welder.mesh.indices.is_empty() {
        return Err(format!("{} contains no triangles", path.display()));
    }
    Ok(welder.mesh)
}

/// Bits of a coordinate for exact comparison, with -0.0 taken as 0.0 (the
/// same value, which an exporter may write either way).
fn bits([x, y, z]: [f32; 3]) -> [u32; 3] {
    [
        (x + 0.0).to_bits(),
        (y + 0.0).to_bits(),
        (z + 0.0).to_bits(),
    ]
}

/// mesh-loader repeats every vertex for each triangle corner that uses it (a
/// COLLADA upper arm of the UR5 comes out with 88 308 vertices for 24 198
/// distinct ones). The welder keeps one vertex per distinct (position, normal)
/// pair of the file: corners that share both are one vertex, so a smooth
/// surface is connected, while a crease, where the file gives one position two
/// normals, stays split. Equality is exact (the values the file holds, as
/// f32); vertices no triangle uses are dropped. Triangles keep their order and
/// winding.
#[derive(Default)]
struct Welder {
    mesh: TriangleMesh,
    index_of: HashMap<([u32; 3], [u32; 3]), u32>,
}

impl Welder {
    /// Adds one sub-mesh: `corners` and `normals` (when given, one per corner)
    /// indexed by `faces`, every index within `corners`.
    fn add(&mut self, corners: &[[f32; 3]], normals: Option<&[[f32; 3]]>, faces: &[[u32; 3]]) {
        let Self { mesh, index_of } = self;
        mesh.indices.extend(faces.iter().map(|face| {
            face.map(|corner| {
                let corner = corner as usize;
                let position = corners[corner];
                let normal = normals.map_or([0; 3], |n| bits(n[corner]));
                *index_of.entry((bits(position), normal)).or_insert_with(|| {
                    mesh.vertices.push(Point3::new(
                        position[0] as f64,
                        position[1] as f64,
                        position[2] as f64,
                    ));
                    (mesh.vertices.len() - 1) as u32
                })
            })
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weld(
        corners: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        faces: &[[u32; 3]],
    ) -> TriangleMesh {
        let mut welder = Welder::default();
        welder.add(corners, normals, faces);
        welder.mesh
    }

    /// The triangles as position triples, to compare meshes whatever their indexing.
    fn triangle_positions(mesh: &TriangleMesh) -> Vec<[Point3<f64>; 3]> {
        mesh.indices
            .iter()
            .map(|t| t.map(|i| mesh.vertices[i as usize]))
            .collect()
    }

    /// Two triangles of a square with their corners repeated, as the loader
    /// gives them: the shared edge welds when the normals agree and stays
    /// split (a crease) when they differ; the triangles are unchanged.
    #[test]
    fn corners_weld_by_position_and_normal() {
        let corners = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        let faces = [[0, 1, 2], [3, 4, 5]];
        let up = [[0.0, 0.0, 1.0]; 6];
        let flat = weld(&corners, Some(&up), &faces);
        assert_eq!(flat.vertices.len(), 4);
        assert_eq!(flat.indices, vec![[0, 1, 2], [0, 2, 3]]);

        let mut creased = up;
        for n in &mut creased[3..] {
            *n = [0.0, 1.0, 0.0];
        }
        let split = weld(&corners, Some(&creased), &faces);
        assert_eq!(split.vertices.len(), 6);
        assert_eq!(triangle_positions(&split), triangle_positions(&flat));

        // No normals: by position alone; -0.0 is 0.0.
        let mut signed = corners;
        signed[3] = [-0.0, 0.0, -0.0];
        assert_eq!(weld(&signed, None, &faces).vertices.len(), 4);
    }

    /// A vertex no triangle names is not kept.
    #[test]
    fn unused_vertices_are_dropped() {
        let corners = [
            [0.0, 0.0, 0.0],
            [9.0, 9.0, 9.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        let mesh = weld(&corners, None, &[[0, 2, 3]]);
        assert_eq!(mesh.vertices.len(), 3);
        assert!(!mesh.vertices.contains(&Point3::new(9.0, 9.0, 9.0)));
    }
}
