//! The WGSL sources, compiled into the crate.

/// Lit, instanced solids.
pub const MESH_WGSL: &str = include_str!("shaders/mesh.wgsl");
/// Unlit lines.
pub const LINE_WGSL: &str = include_str!("shaders/line.wgsl");

#[cfg(test)]
mod tests {
    use super::*;

    /// Parses and validates a shader with naga, with the capabilities of WebGL2 (the most
    /// restrictive target), so a shader error shows up without a GPU.
    fn validate(name: &str, source: &str) {
        let module = naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
        let mut validator = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        );
        validator
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
        let entry_points: Vec<&str> = module
            .entry_points
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        assert_eq!(entry_points, ["vs_main", "fs_main"], "{name}");
    }

    #[test]
    fn mesh_shader_is_valid_wgsl() {
        validate("mesh.wgsl", MESH_WGSL);
    }

    #[test]
    fn line_shader_is_valid_wgsl() {
        validate("line.wgsl", LINE_WGSL);
    }

    #[test]
    fn a_broken_shader_is_caught() {
        let broken = MESH_WGSL.replace("let n = normalize", "let n = normalise");
        assert!(
            naga::front::wgsl::parse_str(&broken)
                .map_err(|_| ())
                .and_then(|m| {
                    naga::valid::Validator::new(
                        naga::valid::ValidationFlags::all(),
                        naga::valid::Capabilities::empty(),
                    )
                    .validate(&m)
                    .map(|_| ())
                    .map_err(|_| ())
                })
                .is_err()
        );
    }
}
