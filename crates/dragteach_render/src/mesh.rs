//! The unit shapes every solid in a scene is an instance of.

use std::f32::consts::TAU;

/// A mesh vertex: position and unit normal in the shape's own frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MeshVertex {
    /// Position.
    pub position: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
}

/// An indexed triangle list.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshData {
    /// Vertices.
    pub vertices: Vec<MeshVertex>,
    /// Counter-clockwise triangles seen from outside.
    pub indices: Vec<u16>,
}

/// The shapes, in the order the renderer keeps their meshes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// Radius 1 about z, from z = 0 to z = 1, capped.
    Cylinder,
    /// Base of radius 1 at z = 0, apex at z = 1, capped.
    Cone,
    /// Radius 1 about the origin.
    Sphere,
    /// Side 1 centred on the origin.
    Cube,
    /// A coarse open cylinder like [`Shape::Cylinder`] (8 sides, no caps): cheap thin
    /// tubes for the trail and the path, which may have thousands of segments.
    Tube,
}

/// How many shapes there are.
pub const SHAPE_COUNT: usize = 5;

impl Shape {
    /// Every shape, in mesh order.
    pub const ALL: [Shape; SHAPE_COUNT] = [
        Shape::Cylinder,
        Shape::Cone,
        Shape::Sphere,
        Shape::Cube,
        Shape::Tube,
    ];

    /// Position in [`Shape::ALL`].
    pub fn index(self) -> usize {
        match self {
            Shape::Cylinder => 0,
            Shape::Cone => 1,
            Shape::Sphere => 2,
            Shape::Cube => 3,
            Shape::Tube => 4,
        }
    }

    /// The shape's mesh.
    pub fn mesh(self) -> MeshData {
        match self {
            Shape::Cylinder => cylinder(32, true),
            Shape::Tube => cylinder(8, false),
            Shape::Cone => cone(32),
            Shape::Sphere => sphere(24, 16),
            Shape::Cube => cube(),
        }
    }
}

impl MeshData {
    fn push(&mut self, position: [f32; 3], normal: [f32; 3]) -> u16 {
        // The meshes here stay far below u16::MAX vertices.
        let index = self.vertices.len() as u16;
        self.vertices.push(MeshVertex { position, normal });
        index
    }

    /// A flat disc at height `z` facing `+z` (`up`) or `−z`.
    fn disc(&mut self, segments: u16, z: f32, up: bool) {
        let n = if up { 1.0 } else { -1.0 };
        let centre = self.push([0.0, 0.0, z], [0.0, 0.0, n]);
        let first = centre + 1;
        for i in 0..segments {
            let a = TAU * f32::from(i) / f32::from(segments);
            self.push([a.cos(), a.sin(), z], [0.0, 0.0, n]);
        }
        for i in 0..segments {
            let a = first + i;
            let b = first + (i + 1) % segments;
            if up {
                self.indices.extend([centre, a, b]);
            } else {
                self.indices.extend([centre, b, a]);
            }
        }
    }
}

fn cylinder(segments: u16, capped: bool) -> MeshData {
    let mut m = MeshData::default();
    for i in 0..=segments {
        let a = TAU * f32::from(i) / f32::from(segments);
        let (s, c) = a.sin_cos();
        m.push([c, s, 0.0], [c, s, 0.0]);
        m.push([c, s, 1.0], [c, s, 0.0]);
    }
    for i in 0..segments {
        let b0 = 2 * i;
        let (t0, b1, t1) = (b0 + 1, b0 + 2, b0 + 3);
        m.indices.extend([b0, b1, t1, b0, t1, t0]);
    }
    if capped {
        m.disc(segments, 0.0, false);
        m.disc(segments, 1.0, true);
    }
    m
}

fn cone(segments: u16) -> MeshData {
    let mut m = MeshData::default();
    // Slant normal of a cone of radius 1 and height 1: (cos a, sin a, 1) / √2.
    let k = std::f32::consts::FRAC_1_SQRT_2;
    for i in 0..segments {
        let a0 = TAU * f32::from(i) / f32::from(segments);
        let a1 = TAU * f32::from(i + 1) / f32::from(segments);
        let mid = 0.5 * (a0 + a1);
        let b0 = m.push([a0.cos(), a0.sin(), 0.0], [a0.cos() * k, a0.sin() * k, k]);
        let b1 = m.push([a1.cos(), a1.sin(), 0.0], [a1.cos() * k, a1.sin() * k, k]);
        let apex = m.push([0.0, 0.0, 1.0], [mid.cos() * k, mid.sin() * k, k]);
        m.indices.extend([b0, b1, apex]);
    }
    m.disc(segments, 0.0, false);
    m
}

fn sphere(segments: u16, rings: u16) -> MeshData {
    let mut m = MeshData::default();
    for r in 0..=rings {
        let polar = std::f32::consts::PI * f32::from(r) / f32::from(rings);
        let (sp, cp) = polar.sin_cos();
        for s in 0..=segments {
            let a = TAU * f32::from(s) / f32::from(segments);
            let p = [sp * a.cos(), sp * a.sin(), cp];
            m.push(p, p);
        }
    }
    let row = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let a = r * row + s;
            let b = a + row;
            m.indices.extend([a, b, b + 1, a, b + 1, a + 1]);
        }
    }
    m
}

fn cube() -> MeshData {
    let mut m = MeshData::default();
    // Each face: its normal and two in-plane axes with u × v = normal.
    let faces: [([f32; 3], [f32; 3], [f32; 3]); 6] = [
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
        ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
        ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
        ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]),
    ];
    for (n, u, v) in faces {
        let corner = |su: f32, sv: f32| {
            [
                0.5 * (n[0] + su * u[0] + sv * v[0]),
                0.5 * (n[1] + su * u[1] + sv * v[1]),
                0.5 * (n[2] + su * u[2] + sv * v[2]),
            ]
        };
        let a = m.push(corner(-1.0, -1.0), n);
        let b = m.push(corner(1.0, -1.0), n);
        let c = m.push(corner(1.0, 1.0), n);
        let d = m.push(corner(-1.0, 1.0), n);
        m.indices.extend([a, b, c, a, c, d]);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// Every triangle winds counter-clockwise seen from outside: its geometric normal agrees
    /// with the vertex normals, and every index is in range.
    #[test]
    fn meshes_are_closed_outward_facing_and_indexed_in_range() {
        for shape in Shape::ALL {
            let m = shape.mesh();
            assert!(
                !m.indices.is_empty() && m.indices.len() % 3 == 0,
                "{shape:?}"
            );
            for tri in m.indices.chunks(3) {
                let v: Vec<&MeshVertex> = tri.iter().map(|&i| &m.vertices[i as usize]).collect();
                let p: Vec<Vec3> = v.iter().map(|v| Vec3::from(v.position)).collect();
                let face = (p[1] - p[0]).cross(p[2] - p[0]);
                if face.length() < 1e-7 {
                    continue; // degenerate sliver at a sphere pole
                }
                let n = Vec3::from(v[0].normal) + Vec3::from(v[1].normal) + Vec3::from(v[2].normal);
                assert!(face.dot(n) > 0.0, "{shape:?}: inward triangle {tri:?}");
            }
            for v in &m.vertices {
                assert!(
                    (Vec3::from(v.normal).length() - 1.0).abs() < 1e-5,
                    "{shape:?}"
                );
            }
        }
    }

    #[test]
    fn shapes_have_their_documented_extent() {
        let extent = |shape: Shape| {
            let m = shape.mesh();
            let mut lo = Vec3::splat(f32::MAX);
            let mut hi = Vec3::splat(f32::MIN);
            for v in &m.vertices {
                lo = lo.min(Vec3::from(v.position));
                hi = hi.max(Vec3::from(v.position));
            }
            (lo, hi)
        };
        let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-5;
        for shape in [Shape::Cylinder, Shape::Tube] {
            let (lo, hi) = extent(shape);
            assert!(close(lo, Vec3::new(-1.0, -1.0, 0.0)) && close(hi, Vec3::new(1.0, 1.0, 1.0)));
        }
        assert!(Shape::Tube.mesh().indices.len() * 4 < Shape::Cylinder.mesh().indices.len());
        let (lo, hi) = extent(Shape::Cube);
        assert!(close(lo, Vec3::splat(-0.5)) && close(hi, Vec3::splat(0.5)));
        let (lo, hi) = extent(Shape::Sphere);
        assert!(close(lo, Vec3::splat(-1.0)) && close(hi, Vec3::splat(1.0)));
        for (i, s) in Shape::ALL.iter().enumerate() {
            assert_eq!(s.index(), i);
        }
    }
}
