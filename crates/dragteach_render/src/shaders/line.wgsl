// Unlit coloured lines (ground grid, target cross), same globals as the solids.

struct Globals {
    clip_from_world: mat4x4<f32>,
    eye_m: vec4<f32>,
    key_light: vec4<f32>,
    output: vec4<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) colour: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = globals.clip_from_world * vec4<f32>(v.position, 1.0);
    out.colour = v.colour;
    return out;
}

fn encode_srgb(linear: vec3<f32>) -> vec3<f32> {
    let c = clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0));
    let low = c * 12.92;
    let high = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(high, low, c <= vec3<f32>(0.0031308));
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    if globals.output.x > 0.5 {
        return vec4<f32>(encode_srgb(in.colour.rgb), in.colour.a);
    }
    return in.colour;
}
