//! Per-instance GPU data: where a unit shape goes and its colour, and line vertices.

use glam::{Mat3, Mat4, Quat, Vec3};

use crate::palette::Rgba;

/// One placed, coloured unit shape, as the vertex shader reads it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Instance {
    /// World from shape, column-major.
    pub world_from_shape: [[f32; 4]; 4],
    /// Inverse transpose of the linear part, for normals (three columns, w unused).
    pub normal_matrix: [[f32; 4]; 3],
    /// Linear RGBA.
    pub colour: Rgba,
}

impl Instance {
    /// An instance with the given placement, or `None` when the placement is degenerate
    /// (a zero scale, or non-finite numbers) and would draw nothing useful.
    pub fn new(world_from_shape: Mat4, colour: Rgba) -> Option<Self> {
        let linear = Mat3::from_mat4(world_from_shape);
        let det = linear.determinant();
        if !det.is_finite() || det.abs() < 1e-15 || !world_from_shape.is_finite() {
            return None;
        }
        let n = linear.inverse().transpose();
        Some(Self {
            world_from_shape: world_from_shape.to_cols_array_2d(),
            normal_matrix: [
                n.x_axis.extend(0.0).to_array(),
                n.y_axis.extend(0.0).to_array(),
                n.z_axis.extend(0.0).to_array(),
            ],
            colour,
        })
    }
}

/// A vertex of the line list (grid, target cross).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct LineVertex {
    /// World position.
    pub position: [f32; 3],
    /// Linear RGBA.
    pub colour: Rgba,
}

/// Places the unit cylinder (or cone) between two points with the given radius; `None`
/// when the points coincide.
pub fn along(from: Vec3, to: Vec3, radius: f32) -> Option<Mat4> {
    let axis = to - from;
    let length = axis.length();
    if length < 1e-6 || !length.is_finite() {
        return None;
    }
    let rotation = Quat::from_rotation_arc(Vec3::Z, axis / length);
    Some(Mat4::from_scale_rotation_translation(
        Vec3::new(radius, radius, length),
        rotation,
        from,
    ))
}

/// Places the unit sphere at `centre` with the given radius.
pub fn ball(centre: Vec3, radius: f32) -> Mat4 {
    Mat4::from_scale_rotation_translation(Vec3::splat(radius), Quat::IDENTITY, centre)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn along_maps_the_unit_cylinder_ends_onto_the_points() {
        let a = Vec3::new(0.1, 0.2, 0.3);
        let b = Vec3::new(-0.4, 0.5, 0.9);
        let m = along(a, b, 0.05).expect("distinct points");
        assert!((m.transform_point3(Vec3::ZERO) - a).length() < 1e-6);
        assert!((m.transform_point3(Vec3::Z) - b).length() < 1e-6);
        let rim = m.transform_point3(Vec3::X) - a;
        assert!((rim.length() - 0.05).abs() < 1e-6);
        assert!(rim.dot(b - a).abs() < 1e-6);
        assert!(along(a, a, 0.05).is_none());
    }

    #[test]
    fn normals_stay_perpendicular_under_non_uniform_scale() {
        let m = along(Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), 0.1).expect("distinct points");
        let inst = Instance::new(m, [1.0; 4]).expect("invertible");
        let n = Mat3::from_cols(
            Vec3::from_slice(&inst.normal_matrix[0][..3]),
            Vec3::from_slice(&inst.normal_matrix[1][..3]),
            Vec3::from_slice(&inst.normal_matrix[2][..3]),
        );
        // The side normal (1,0,0) of the unit cylinder must stay perpendicular to the axis.
        let side = (n * Vec3::X).normalize();
        assert!(side.dot(Vec3::new(1.0, 1.0, 0.0).normalize()).abs() < 1e-5);
        assert!(Instance::new(Mat4::ZERO, [1.0; 4]).is_none());
    }
}
