//! Mesh loading against counts read from the files themselves: one vertex per
//! distinct (position, normal) pair, every triangle kept in place.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use nalgebra::Point3;
use servo_robot::{Geometry, LoadOptions, MeshLoading, Robot, TriangleMesh};

fn fixture(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(relative)
}

/// A one-link robot whose visual is `mesh`, loaded with meshes required.
fn load_mesh(mesh: &Path) -> std::sync::Arc<TriangleMesh> {
    let urdf = format!(
        r#"<robot name="r"><link name="l"><visual><geometry><mesh filename="{}"/></geometry></visual></link></robot>"#,
        mesh.display()
    );
    let robot = Robot::from_urdf_str(
        &urdf,
        "inline.urdf",
        mesh.parent().unwrap(),
        &LoadOptions::default().with_meshes(MeshLoading::Required),
    )
    .expect("the fixture mesh loads");
    match &robot.links[0].visuals[0].geometry {
        Geometry::Mesh(m) => m.mesh.clone().unwrap(),
        other => panic!("expected a mesh, got {other:?}"),
    }
}

/// What a COLLADA file holds, read with roxmltree: the corners of every
/// triangle in file order (position scaled to metres, normal), as f32 the way
/// a loader reads them.
struct ColladaCorners {
    corners: Vec<([f32; 3], [f32; 3])>,
    geometries: usize,
}

fn read_collada(path: &Path) -> ColladaCorners {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let named = |node: roxmltree::Node, name: &str| node.tag_name().name() == name;
    let unit: f32 = doc
        .descendants()
        .find(|n| named(*n, "unit"))
        .and_then(|n| n.attribute("meter"))
        .map_or(1.0, |m| m.parse().unwrap());
    let floats = |source: roxmltree::Node| -> Vec<f32> {
        let array = source
            .children()
            .find(|n| named(*n, "float_array"))
            .unwrap();
        array
            .text()
            .unwrap()
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect()
    };
    let mut corners = Vec::new();
    let mut geometries = 0;
    for geometry in doc.descendants().filter(|n| named(*n, "geometry")) {
        geometries += 1;
        let by_id = |id: &str| {
            geometry
                .descendants()
                .find(|n| n.attribute("id") == Some(id.trim_start_matches('#')))
                .unwrap()
        };
        for primitive in geometry
            .descendants()
            .filter(|n| named(*n, "triangles") || named(*n, "polylist"))
        {
            if let Some(vcount) = primitive.children().find(|n| named(*n, "vcount")) {
                assert!(
                    vcount.text().unwrap().split_whitespace().all(|v| v == "3"),
                    "the reader below takes polylists of triangles only"
                );
            }
            let inputs: Vec<_> = primitive
                .children()
                .filter(|n| named(*n, "input"))
                .collect();
            let stride = 1 + inputs
                .iter()
                .map(|i| i.attribute("offset").unwrap().parse::<usize>().unwrap())
                .max()
                .unwrap();
            let input = |semantic: &str| {
                let input = inputs
                    .iter()
                    .find(|i| i.attribute("semantic") == Some(semantic))
                    .unwrap();
                let offset: usize = input.attribute("offset").unwrap().parse().unwrap();
                (offset, by_id(input.attribute("source").unwrap()))
            };
            let (vertex_offset, vertices) = input("VERTEX");
            let position_source = vertices
                .children()
                .find(|n| named(*n, "input") && n.attribute("semantic") == Some("POSITION"))
                .unwrap()
                .attribute("source")
                .unwrap();
            let positions = floats(by_id(position_source));
            let (normal_offset, normal_source) = input("NORMAL");
            let normals = floats(normal_source);
            let p: Vec<usize> = primitive
                .children()
                .find(|n| named(*n, "p"))
                .unwrap()
                .text()
                .unwrap()
                .split_whitespace()
                .map(|v| v.parse().unwrap())
                .collect();
            let count: usize = primitive.attribute("count").unwrap().parse().unwrap();
            assert_eq!(p.len(), 3 * count * stride, "<p> holds `count` triangles");
            for tuple in p.chunks(stride) {
                let (i, n) = (3 * tuple[vertex_offset], 3 * tuple[normal_offset]);
                corners.push((
                    [0, 1, 2].map(|k| positions[i + k] * unit),
                    [0, 1, 2].map(|k| normals[n + k]),
                ));
            }
        }
    }
    ColladaCorners {
        corners,
        geometries,
    }
}

/// A link visual of three `<geometry>` elements (separately indexed positions
/// and normals, a `<polylist>`, millimetres; flat faces that give a position
/// several normals, a smooth side, pairs shared between geometries): one
/// vertex per distinct (position, normal) pair of the whole file (52, where
/// mesh-loader gives one per corner, 114), one triangle per file triangle
/// (38), each with its corners where the file puts them.
#[test]
fn a_multi_geometry_collada_mesh_has_one_vertex_per_distinct_position_and_normal() {
    let path = fixture("meshes/three_part_link.dae");
    let file = read_collada(&path);
    assert_eq!(file.geometries, 3);
    let bits = |v: [f32; 3]| v.map(|c| (c + 0.0).to_bits());
    let distinct: HashSet<_> = file
        .corners
        .iter()
        .map(|&(p, n)| (bits(p), bits(n)))
        .collect();
    let distinct_positions: HashSet<_> = file.corners.iter().map(|&(p, _)| bits(p)).collect();
    // The fixture does what it is for: some positions carry several normals.
    assert!(distinct_positions.len() < distinct.len());
    assert!(distinct.len() < file.corners.len());

    let mesh = load_mesh(&path);
    assert_eq!(mesh.vertices.len(), distinct.len());
    assert_eq!(mesh.indices.len() * 3, file.corners.len());
    // The same triangles (corner positions, in winding order), whatever order
    // the loader visits the geometries in.
    let mut want: Vec<[[u32; 3]; 3]> = file
        .corners
        .chunks(3)
        .map(|t| [t[0].0, t[1].0, t[2].0].map(bits))
        .collect();
    let mut got: Vec<[[u32; 3]; 3]> = mesh
        .indices
        .iter()
        .map(|t| {
            t.map(|i| {
                let v = mesh.vertices[i as usize];
                bits([v.x as f32, v.y as f32, v.z as f32])
            })
        })
        .collect();
    want.sort_unstable();
    got.sort_unstable();
    assert!(want == got, "the loaded triangles are the file's");
}

/// STL gives every facet one normal: facets that share an edge and their
/// normal share vertices. The fixture's finger is a box of 12 facets (six
/// faces, two coplanar facets each): 6 faces x 4 corners.
#[test]
fn an_stl_box_welds_to_four_vertices_per_face() {
    let mesh = load_mesh(&fixture(
        "servo_picker_description/meshes/visual/finger.stl",
    ));
    assert_eq!(mesh.indices.len(), 12);
    assert_eq!(mesh.vertices.len(), 24);
}

/// A strip of triangles cut at a vertex limit: every part within the limit,
/// the triangles (as corner positions) unchanged and in order, and a mesh
/// within the limit left whole.
#[test]
fn split_keeps_every_triangle_within_the_vertex_limit() {
    // A zig-zag strip: triangle k uses vertices k, k + 1, k + 2.
    let vertices: Vec<Point3<f64>> = (0..1000)
        .map(|i| Point3::new(i as f64, (i % 2) as f64, 0.0))
        .collect();
    let indices: Vec<[u32; 3]> = (0..998).map(|k| [k, k + 1, k + 2]).collect();
    let mesh = TriangleMesh { vertices, indices };
    let corners = |m: &TriangleMesh| -> Vec<Point3<f64>> {
        m.indices
            .iter()
            .flat_map(|t| t.map(|i| m.vertices[i as usize]))
            .collect()
    };
    for limit in [3, 4, 100, 999] {
        let parts = mesh.split(limit);
        assert!(parts.len() > 1, "limit {limit}");
        assert!(
            parts.iter().all(|p| p.vertices.len() <= limit),
            "limit {limit}"
        );
        let joined: Vec<Point3<f64>> = parts.iter().flat_map(corners).collect();
        assert_eq!(joined, corners(&mesh), "limit {limit}");
    }
    // 100 vertices a part: 98 triangles each, the strip's overlap repeated.
    assert_eq!(mesh.split(100).len(), 11);
    assert_eq!(mesh.split(1000), vec![mesh.clone()]);
}
