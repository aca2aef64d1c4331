// lanekeep road scene: flat-shaded geometry with sunlight, procedural texture noise on
// grass and asphalt, and distance haze towards the sky colour.
//
// Two shadings of it, with the same pixels bit for bit: `vs_main`/`fs_main`, drawn, and
// `vs_reference`/`fs_reference`, the shader as it was, kept to test the first against
// (`Shading` in crates/render/src/gpu.rs). The reference branches on the material; a
// software rasterizer shades a group of pixels together and runs every branch that any of
// them takes, so on lavapipe and llvmpipe every pixel paid for all three noise lookups.
// `fs_main` looks up two, whatever the material, with the material choosing their
// weights: 1 and 0 where the reference takes one lookup, 1 and 0 on its factor where it
// takes none, which are exact in IEEE arithmetic (fused or not). Every quad has one
// material, so `fs_main` reads it unblended (`flat`); the reference rounds the
// interpolated value to the same integer.

struct Camera {
    view_proj: mat4x4<f32>,
    // xyz: eye position (track coordinates, z up).
    eye: vec4<f32>,
    // xyz: unit vector towards the sun.
    sun: vec4<f32>,
    // rgb: sky / haze colour.
    sky: vec4<f32>,
    // x: haze distance scale (m), y: ambient light, z: direct light.
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> cam: Camera;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    // 0: plain, 1: grass noise, 2: asphalt noise, 3: paint.
    @location(3) material: f32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) @interpolate(flat) material: f32,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var o: VertexOut;
    o.clip = cam.view_proj * vec4<f32>(v.position, 1.0);
    o.world = v.position;
    o.normal = v.normal;
    o.color = v.color;
    o.material = v.material;
    return o;
}

struct VertexOutReference {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) material: f32,
};

@vertex
fn vs_reference(v: VertexIn) -> VertexOutReference {
    var o: VertexOutReference;
    o.clip = cam.view_proj * vec4<f32>(v.position, 1.0);
    o.world = v.position;
    o.normal = v.normal;
    o.color = v.color;
    o.material = v.material;
    return o;
}

fn hash2(p: vec2<f32>) -> f32 {
    let q = fract(p * vec2<f32>(0.1031, 0.1030));
    let r = q + dot(q, q.yx + 33.33);
    return fract((r.x + r.y) * r.x);
}

fn value_noise(p: vec2<f32>) -> f32 {
    let i = floor(p);
    let f = fract(p);
    let u = f * f * (3.0 - 2.0 * f);
    let a = hash2(i);
    let b = hash2(i + vec2<f32>(1.0, 0.0));
    let c = hash2(i + vec2<f32>(0.0, 1.0));
    let d = hash2(i + vec2<f32>(1.0, 1.0));
    return mix(mix(a, b, u.x), mix(c, d, u.x), u.y);
}

@fragment
fn fs_main(i: VertexOut) -> @location(0) vec4<f32> {
    // The reference's noise and its factor, a + b * noise: grass 0.78 + 0.44 * (0.65 *
    // noise(xy 0.08) + 0.35 * noise(xy 0.9)), asphalt 0.92 + 0.16 * noise(xy 1.7), and
    // the factor 1 (no noise) for everything else.
    let m = i32(round(i.material));
    let grass = m == 1;
    let asphalt = m == 2;
    let w1 = select(select(0.0, 1.0, asphalt), 0.65, grass);
    let s1 = select(1.7, 0.08, grass);
    let w2 = select(0.0, 0.35, grass);
    let a = select(select(1.0, 0.92, asphalt), 0.78, grass);
    let b = select(select(0.0, 0.16, asphalt), 0.44, grass);
    let noise = w1 * value_noise(i.world.xy * s1) + w2 * value_noise(i.world.xy * 0.9);
    let albedo = i.color * (a + b * noise);
    let n = normalize(i.normal);
    let light = cam.params.y + cam.params.z * max(dot(n, cam.sun.xyz), 0.0);
    var color = albedo * light;
    let d = distance(i.world, cam.eye.xyz);
    let haze = 1.0 - exp(-d / cam.params.x);
    color = mix(color, cam.sky.rgb, haze);
    return vec4<f32>(clamp(color, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}

@fragment
fn fs_reference(i: VertexOutReference) -> @location(0) vec4<f32> {
    var albedo = i.color;
    let m = i32(round(i.material));
    if (m == 1) {
        // Grass: large patches and fine speckle.
        let n = 0.65 * value_noise(i.world.xy * 0.08) + 0.35 * value_noise(i.world.xy * 0.9);
        albedo = albedo * (0.78 + 0.44 * n);
    } else if (m == 2) {
        let n = value_noise(i.world.xy * 1.7);
        albedo = albedo * (0.92 + 0.16 * n);
    }
    let n = normalize(i.normal);
    let light = cam.params.y + cam.params.z * max(dot(n, cam.sun.xyz), 0.0);
    var color = albedo * light;
    let d = distance(i.world, cam.eye.xyz);
    let haze = 1.0 - exp(-d / cam.params.x);
    color = mix(color, cam.sky.rgb, haze);
    return vec4<f32>(clamp(color, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}
