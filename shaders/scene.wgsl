// lanekeep road scene: flat-shaded geometry with sunlight, procedural texture noise on
// grass and asphalt, and distance haze towards the sky colour.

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
    @location(3) material: f32,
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
