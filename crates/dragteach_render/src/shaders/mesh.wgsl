// Lit, instanced solids: every instance places a unit shape and gives it a colour.
// Lighting is computed in linear RGB; `globals.output.x > 0.5` asks the shader to encode
// sRGB itself (for a linear target such as Rgba8Unorm), so linear and sRGB targets look alike.

struct Globals {
    clip_from_world: mat4x4<f32>,
    eye_m: vec4<f32>,
    // Unit vector towards the key light, world frame.
    key_light: vec4<f32>,
    // x: encode sRGB in the shader (1) or leave it to the target (0).
    output: vec4<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) model_0: vec4<f32>,
    @location(3) model_1: vec4<f32>,
    @location(4) model_2: vec4<f32>,
    @location(5) model_3: vec4<f32>,
    @location(6) normal_0: vec4<f32>,
    @location(7) normal_1: vec4<f32>,
    @location(8) normal_2: vec4<f32>,
    @location(9) colour: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world_position: vec3<f32>,
    @location(1) world_normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let world_from_shape = mat4x4<f32>(v.model_0, v.model_1, v.model_2, v.model_3);
    let normal_matrix = mat3x3<f32>(v.normal_0.xyz, v.normal_1.xyz, v.normal_2.xyz);
    let world = world_from_shape * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    out.clip = globals.clip_from_world * world;
    out.world_position = world.xyz;
    out.world_normal = normal_matrix * v.normal;
    out.colour = v.colour;
    return out;
}

fn encode_srgb(linear: vec3<f32>) -> vec3<f32> {
    let c = clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0));
    let low = c * 12.92;
    let high = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(high, low, c <= vec3<f32>(0.0031308));
}

fn finish(linear: vec3<f32>, alpha: f32) -> vec4<f32> {
    if globals.output.x > 0.5 {
        return vec4<f32>(encode_srgb(linear), alpha);
    }
    return vec4<f32>(linear, alpha);
}

@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    // Only double-sided solids (zones) show back faces: lit as seen from the viewer's side.
    let n = normalize(in.world_normal) * select(-1.0, 1.0, front);
    let to_eye = normalize(globals.eye_m.xyz - in.world_position);
    let l = globals.key_light.xyz;
    let albedo = in.colour.rgb;

    // Hemisphere ambient: sky above, ground bounce below.
    let sky = vec3<f32>(0.42, 0.44, 0.48);
    let ground = vec3<f32>(0.16, 0.15, 0.14);
    let ambient = mix(ground, sky, 0.5 + 0.5 * n.z);

    let diffuse = max(dot(n, l), 0.0);
    // A weak fill from the viewer so faces turned from the key light keep their shape.
    let fill = 0.25 * max(dot(n, to_eye), 0.0);
    let half_vector = normalize(l + to_eye);
    let specular = 0.3 * pow(max(dot(n, half_vector), 0.0), 48.0) * step(0.0, dot(n, l));

    let lit = albedo * (ambient + 0.85 * diffuse + fill) + vec3<f32>(specular);
    return finish(lit, in.colour.a);
}
