//! Mesh files a robot description names: STL (binary and ASCII, with `stl_io`) and glTF 2.0
//! (binary `.glb`, or `.gltf` with its buffers embedded as `data:` URIs, with `gltf`), read
//! into one triangle list each.
//!
//! STL triangles are drawn flat (each corner takes its face's normal, worked out from the
//! corners: many exporters write zero normals). A glTF's meshes are taken from its default
//! scene (the first, or every node when it has none), each placed by its node's transform;
//! a primitive without normals is drawn flat.

use std::io::Cursor;

use base64::Engine;
use glam::{Mat3, Mat4, Vec3};

use crate::mesh::MeshVertex;

/// A mesh read from a file: triangles with their normals, in the file's own frame and units.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleMesh {
    /// Vertices.
    pub vertices: Vec<MeshVertex>,
    /// Triangles, three indices each.
    pub indices: Vec<u32>,
}

impl TriangleMesh {
    /// How many triangles it has.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// The smallest box holding every vertex, `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut points = self.vertices.iter().map(|v| Vec3::from(v.position));
        let first = points.next()?;
        Some(points.fold((first, first), |(lo, hi), p| (lo.min(p), hi.max(p))))
    }

    /// A flat-shaded triangle: three vertices of their own with the face's normal. A
    /// degenerate or non-finite triangle is skipped.
    fn push_flat(&mut self, corners: [Vec3; 3]) {
        let normal = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
        let length = normal.length();
        if !(length.is_finite() && length > 0.0) {
            return;
        }
        let normal = (normal / length).to_array();
        let first = self.vertices.len() as u32;
        for c in corners {
            self.vertices.push(MeshVertex {
                position: c.to_array(),
                normal,
            });
        }
        self.indices.extend([first, first + 1, first + 2]);
    }
}

/// Why a mesh file could not be read.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum MeshError {
    /// The file's format is not one read here.
    #[error(
        "mesh {name:?}: not a format dragteach reads (binary or ASCII STL, glTF .glb or .gltf with embedded buffers)"
    )]
    UnknownFormat {
        /// The file's name.
        name: String,
    },
    /// The file is malformed.
    #[error("mesh {name:?}: {reason}")]
    Malformed {
        /// The file's name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// The file has no triangles.
    #[error("mesh {name:?} has no triangles")]
    Empty {
        /// The file's name.
        name: String,
    },
}

/// Reads a mesh file's bytes. The name's ending picks the format (`.stl`, `.glb`, `.gltf`;
/// any other ending, `.dae` or `.obj` say, is refused as unknown); a name without one is
/// sniffed: a GLB by its magic, a glTF by a leading `{`, STL otherwise.
///
/// # Examples
/// ```
/// let ascii = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n\
///               vertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
/// let mesh = dragteach_render::read_mesh("t.stl", ascii)?;
/// assert_eq!(mesh.triangle_count(), 1);
/// assert_eq!(mesh.vertices[0].normal, [0.0, 0.0, 1.0]);
/// # Ok::<(), dragteach_render::MeshError>(())
/// ```
pub fn read_mesh(name: &str, bytes: &[u8]) -> Result<TriangleMesh, MeshError> {
    let lower = name.to_ascii_lowercase();
    let file = lower.rsplit(['/', '\\']).next().unwrap_or(&lower);
    let ending = file.rsplit_once('.').map(|(_, e)| e);
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace()).copied();
    let gltf = match ending {
        Some("glb" | "gltf") => true,
        Some("stl") => false,
        None => bytes.starts_with(b"glTF") || first == Some(b'{'),
        Some(_) => return Err(MeshError::UnknownFormat { name: name.into() }),
    };
    let mesh = if gltf {
        read_gltf(name, bytes)?
    } else {
        read_stl(name, bytes)?
    };
    if mesh.indices.is_empty() {
        return Err(MeshError::Empty { name: name.into() });
    }
    Ok(mesh)
}

fn malformed(name: &str, reason: impl std::fmt::Display) -> MeshError {
    MeshError::Malformed {
        name: name.into(),
        reason: reason.to_string(),
    }
}

fn read_stl(name: &str, bytes: &[u8]) -> Result<TriangleMesh, MeshError> {
    let mut cursor = Cursor::new(bytes);
    let reader = stl_io::create_stl_reader(&mut cursor).map_err(|e| malformed(name, e))?;
    let mut mesh = TriangleMesh::default();
    for triangle in reader {
        let triangle = triangle.map_err(|e| malformed(name, e))?;
        mesh.push_flat(triangle.vertices.map(|v| Vec3::from(v.0)));
    }
    Ok(mesh)
}

fn read_gltf(name: &str, bytes: &[u8]) -> Result<TriangleMesh, MeshError> {
    let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| malformed(name, e))?;
    // Every buffer's bytes: the GLB's binary chunk, or a `data:` URI decoded.
    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for buffer in gltf.buffers() {
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => gltf
                .blob
                .clone()
                .ok_or_else(|| malformed(name, "its buffer names a binary chunk it lacks"))?,
            gltf::buffer::Source::Uri(uri) => {
                let Some((_, encoded)) = uri
                    .strip_prefix("data:")
                    .and_then(|rest| rest.split_once(";base64,"))
                else {
                    return Err(malformed(
                        name,
                        format!(
                            "its buffer {uri:?} is a file of its own; save the mesh as .glb, or with its buffers embedded"
                        ),
                    ));
                };
                base64::engine::general_purpose::STANDARD
                    .decode(encoded)
                    .map_err(|e| malformed(name, format!("its buffer's data URI: {e}")))?
            }
        };
        if data.len() < buffer.length() {
            return Err(malformed(
                name,
                format!(
                    "buffer {} holds {} bytes of the {} it declares",
                    buffer.index(),
                    data.len(),
                    buffer.length()
                ),
            ));
        }
        buffers.push(data);
    }
    let mut mesh = TriangleMesh::default();
    let roots: Vec<gltf::Node<'_>> = match gltf.default_scene().or_else(|| gltf.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        None => gltf.nodes().collect(),
    };
    // Depth-first through the node tree, each node's transform after its parent's; a node
    // tree deeper than the document has nodes is a cycle.
    let mut stack: Vec<(gltf::Node<'_>, Mat4, usize)> =
        roots.into_iter().map(|n| (n, Mat4::IDENTITY, 0)).collect();
    let node_count = gltf.nodes().len();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > node_count {
            return Err(malformed(name, "its node tree has a cycle"));
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(m) = node.mesh() {
            for primitive in m.primitives() {
                add_primitive(name, &mut mesh, &primitive, &buffers, world)?;
            }
        }
        for child in node.children() {
            stack.push((child, world, depth + 1));
        }
    }
    Ok(mesh)
}

fn add_primitive(
    name: &str,
    mesh: &mut TriangleMesh,
    primitive: &gltf::Primitive<'_>,
    buffers: &[Vec<u8>],
    world: Mat4,
) -> Result<(), MeshError> {
    if primitive.mode() != gltf::mesh::Mode::Triangles {
        // Points and lines have no surface to draw.
        return Ok(());
    }
    let reader = primitive.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
    let positions: Vec<Vec3> = reader
        .read_positions()
        .ok_or_else(|| malformed(name, "a primitive has no positions"))?
        .map(|p| world.transform_point3(Vec3::from(p)))
        .collect();
    let indices: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    if let Some(&bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
        return Err(malformed(
            name,
            format!(
                "a primitive's index {bad} is past its {} vertices",
                positions.len()
            ),
        ));
    }
    match reader.read_normals() {
        Some(normals) => {
            let turn = Mat3::from_mat4(world).inverse().transpose();
            let normals: Vec<Vec3> = normals
                .map(|n| (turn * Vec3::from(n)).normalize_or_zero())
                .collect();
            if normals.len() != positions.len() {
                return Err(malformed(
                    name,
                    "a primitive has fewer normals than vertices",
                ));
            }
            let first = mesh.vertices.len() as u32;
            mesh.vertices
                .extend(positions.iter().zip(&normals).map(|(p, n)| MeshVertex {
                    position: p.to_array(),
                    normal: n.to_array(),
                }));
            mesh.indices.extend(
                indices
                    .chunks_exact(3)
                    .flat_map(|t| [first + t[0], first + t[1], first + t[2]]),
            );
        }
        None => {
            for t in indices.chunks_exact(3) {
                mesh.push_flat([
                    positions[t[0] as usize],
                    positions[t[1] as usize],
                    positions[t[2] as usize],
                ]);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube's 12 triangles, corners at 0 and 1, counter-clockwise seen from outside.
    fn cube_triangles() -> Vec<[Vec3; 3]> {
        let c = |i: u32| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32);
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        quads
            .iter()
            .flat_map(|q| [[c(q[0]), c(q[1]), c(q[2])], [c(q[0]), c(q[2]), c(q[3])]])
            .collect()
    }

    fn binary_stl(triangles: &[[Vec3; 3]]) -> Vec<u8> {
        // Written with the crate's own writer, stored normals zero (as some exporters do).
        let tris: Vec<stl_io::Triangle> = triangles
            .iter()
            .map(|t| stl_io::Triangle {
                normal: stl_io::Normal::new([0.0; 3]),
                vertices: t.map(|v| stl_io::Vertex::new(v.to_array())),
            })
            .collect();
        let mut out = Vec::new();
        stl_io::write_stl(&mut out, tris.iter()).expect("writes");
        out
    }

    fn ascii_stl(triangles: &[[Vec3; 3]]) -> String {
        let mut s = String::from("solid cube\n");
        for t in triangles {
            s.push_str("  facet normal 0 0 0\n    outer loop\n");
            for v in t {
                s.push_str(&format!("      vertex {} {} {}\n", v.x, v.y, v.z));
            }
            s.push_str("    endloop\n  endfacet\n");
        }
        s.push_str("endsolid cube\n");
        s
    }

    /// A GLB of one triangle list (positions, u16 indices) under a node translated by
    /// `offset`, made byte by byte as the glTF 2.0 specification lays it out.
    fn glb(triangles: &[[Vec3; 3]], offset: Vec3) -> Vec<u8> {
        let mut bin = Vec::new();
        let count = triangles.len() * 3;
        for t in triangles {
            for v in t {
                for x in v.to_array() {
                    bin.extend(x.to_le_bytes());
                }
            }
        }
        let positions_len = bin.len();
        for i in 0..count as u16 {
            bin.extend(i.to_le_bytes());
        }
        let indices_len = bin.len() - positions_len;
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        let json = format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
            "nodes":[{{"mesh":0,"translation":[{},{},{}]}}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
            "accessors":[
              {{"bufferView":0,"componentType":5126,"count":{count},"type":"VEC3","min":[0,0,0],"max":[1,1,1]}},
              {{"bufferView":1,"componentType":5123,"count":{count},"type":"SCALAR"}}],
            "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{positions_len}}},
                           {{"buffer":0,"byteOffset":{positions_len},"byteLength":{indices_len}}}],
            "buffers":[{{"byteLength":{}}}]}}"#,
            offset.x,
            offset.y,
            offset.z,
            bin.len()
        );
        let mut json = json.into_bytes();
        while json.len() % 4 != 0 {
            json.push(b' ');
        }
        let mut out = Vec::new();
        out.extend(b"glTF");
        out.extend(2u32.to_le_bytes());
        out.extend(((12 + 8 + json.len() + 8 + bin.len()) as u32).to_le_bytes());
        out.extend((json.len() as u32).to_le_bytes());
        out.extend(b"JSON");
        out.extend(&json);
        out.extend((bin.len() as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(&bin);
        out
    }

    /// Every normal points out of the unit cube: along the face it belongs to, away from the
    /// cube's centre.
    fn assert_outward_cube(mesh: &TriangleMesh, centre: Vec3) {
        assert_eq!(mesh.triangle_count(), 12);
        for t in mesh.indices.chunks(3) {
            let v = &mesh.vertices[t[0] as usize];
            let n = Vec3::from(v.normal);
            let middle = t
                .iter()
                .map(|&i| Vec3::from(mesh.vertices[i as usize].position))
                .sum::<Vec3>()
                / 3.0;
            assert!((n.length() - 1.0).abs() < 1e-6);
            assert!(n.dot(middle - centre) > 0.0, "{n} at {middle}");
        }
        let (lo, hi) = mesh.bounds().expect("vertices");
        assert!((lo - (centre - 0.5)).length() < 1e-6 && (hi - (centre + 0.5)).length() < 1e-6);
    }

    #[test]
    fn binary_and_ascii_stl_read_as_the_same_flat_shaded_cube() {
        let cube = cube_triangles();
        let binary = read_mesh("cube.stl", &binary_stl(&cube)).expect("binary STL");
        let ascii = read_mesh("CUBE.STL", ascii_stl(&cube).as_bytes()).expect("ASCII STL");
        assert_outward_cube(&binary, Vec3::splat(0.5));
        assert_eq!(binary, ascii);
    }

    #[test]
    fn a_glb_reads_with_its_node_transform() {
        let offset = Vec3::new(0.25, -1.0, 2.0);
        let mesh = read_mesh("cube.glb", &glb(&cube_triangles(), offset)).expect("GLB");
        assert_outward_cube(&mesh, Vec3::splat(0.5) + offset);
    }

    #[test]
    fn a_gltf_with_an_embedded_buffer_reads_and_one_with_a_file_buffer_says_so() {
        // The GLB's JSON with its binary chunk moved into a data URI.
        let glb = glb(&cube_triangles(), Vec3::ZERO);
        let json_len = u32::from_le_bytes(glb[12..16].try_into().expect("4 bytes")) as usize;
        let json = std::str::from_utf8(&glb[20..20 + json_len]).expect("UTF-8");
        let bin = &glb[20 + json_len + 8..];
        let encoded = base64::engine::general_purpose::STANDARD.encode(bin);
        let with = |uri: &str| {
            json.trim_end().replacen(
                r#""buffers":[{"#,
                &format!(r#""buffers":[{{"uri":"{uri}","#),
                1,
            )
        };
        let embedded = with(&format!("data:application/octet-stream;base64,{encoded}"));
        let mesh = read_mesh("cube.gltf", embedded.as_bytes()).expect("glTF");
        assert_outward_cube(&mesh, Vec3::splat(0.5));
        let external = with("cube.bin");
        let e = read_mesh("cube.gltf", external.as_bytes()).expect_err("a file buffer");
        assert!(e.to_string().contains("\"cube.bin\""), "{e}");
    }

    #[test]
    fn bad_files_get_errors_naming_them() {
        let cut = &binary_stl(&cube_triangles())[..200];
        for (name, bytes) in [
            ("cut.stl", cut),
            ("cut.glb", &glb(&cube_triangles(), Vec3::ZERO)[..100]),
            ("junk.gltf", b"{ not json".as_slice()),
            ("empty.stl", b"solid e\nendsolid e\n".as_slice()),
            ("mesh.dae", b"<COLLADA/>".as_slice()),
            ("big.obj", &[b'v'; 200][..]),
        ] {
            let e = read_mesh(name, bytes).expect_err(name);
            assert!(e.to_string().contains(name), "{e}");
        }
        for name in ["mesh.dae", "big.obj"] {
            let bytes = [b'v'; 200];
            let e = read_mesh(name, &bytes).expect_err(name);
            assert!(matches!(e, MeshError::UnknownFormat { .. }), "{e}");
        }
        // Without an ending the contents decide.
        let cube = binary_stl(&cube_triangles());
        assert_eq!(read_mesh("cube", &cube).expect("STL").triangle_count(), 12);
        let glb = glb(&cube_triangles(), Vec3::ZERO);
        assert_eq!(read_mesh("cube", &glb).expect("GLB").triangle_count(), 12);
        let nan = ascii_stl(&[
            [Vec3::NAN, Vec3::X, Vec3::Y],
            [Vec3::ZERO, Vec3::X, Vec3::Y],
        ]);
        let e = read_mesh("nan.stl", nan.as_bytes()).expect_err("a NaN corner");
        assert!(e.to_string().contains("nan.stl"), "{e}");
        // A triangle with no area (or a non-finite corner, in binary) is skipped.
        let flat = binary_stl(&[
            [Vec3::ZERO, Vec3::X, Vec3::X * 2.0],
            [Vec3::NAN, Vec3::X, Vec3::Y],
            [Vec3::ZERO, Vec3::X, Vec3::Y],
        ]);
        let mesh = read_mesh("flat.stl", &flat).expect("one good triangle");
        assert_eq!(mesh.triangle_count(), 1);
    }
}
