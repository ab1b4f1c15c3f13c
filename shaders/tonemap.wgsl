// envscope: standalone (not prefixed with common.wgsl; the generated codes still are)
// Display pass: accumulation (rgb sum, a = samples) -> exposure -> tone map -> sRGB target.
// Mirror: tonemap::ToneMap::apply (clamp, reinhard, aces) and tonemap::srgb_encode.

struct Display {
    // exposure scale 2^ev, offset, tone map (TONEMAP_*), unused
    params: vec4f,
}

@group(0) @binding(0) var<uniform> display: Display;
@group(0) @binding(1) var accum: texture_2d<f32>;

struct VsOut {
    @builtin(position) pos: vec4f,
}

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> VsOut {
    // One triangle covering the viewport.
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    var out: VsOut;
    out.pos = vec4f(x, y, 0.0, 1.0);
    return out;
}

// Mirror: tonemap::srgb_encode
fn srgb_encode(x: f32) -> f32 {
    if (x <= 0.0031308) {
        return 12.92 * max(x, 0.0);
    }
    return 1.055 * pow(x, 1.0 / 2.4) - 0.055;
}

// Mirror: tonemap::aces_fitted (Stephen Hill's fit of the ACES RRT + ODT)
fn aces(c: vec3f) -> vec3f {
    // WGSL matrices are column-major: these are the transposes of the Rust row-major tables.
    let m_in = mat3x3f(vec3f(0.59719, 0.07600, 0.02840), vec3f(0.35458, 0.90834, 0.13383), vec3f(0.04823, 0.01566, 0.83777));
    let m_out = mat3x3f(vec3f(1.60475, -0.10208, -0.00327), vec3f(-0.53108, 1.10813, -0.07276), vec3f(-0.07367, -0.00605, 1.07602));
    let v = m_in * max(c, vec3f(0.0));
    let a = v * (v + 0.0245786) - 0.000090537;
    let b = v * (0.983729 * v + 0.432951) + 0.238081;
    return clamp(m_out * (a / b), vec3f(0.0), vec3f(1.0));
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4f {
    let dims = textureDimensions(accum);
    let p = vec2u(min(u32(in.pos.x), dims.x - 1u), min(u32(in.pos.y), dims.y - 1u));
    let a = textureLoad(accum, p, 0);
    var c = select(vec3f(0.0), a.xyz / a.w, a.w > 0.0) * display.params.x + vec3f(display.params.y);
    let tm = u32(display.params.z);
    if (tm == TONEMAP_REINHARD) {
        c = max(c, vec3f(0.0)) / (vec3f(1.0) + max(c, vec3f(0.0)));
    } else if (tm == TONEMAP_ACES) {
        c = aces(c);
    }
    // TONEMAP_CLAMP: clamp only.
    c = clamp(c, vec3f(0.0), vec3f(1.0));
    return vec4f(srgb_encode(c.x), srgb_encode(c.y), srgb_encode(c.z), 1.0);
}
