// envscope WGSL library: mapping, sampling, GGX, the environment light and the scene.
// Every function with a Rust twin names it in a "Mirror" comment; the parity tests
// (tests/gpu.rs) run both on fixed inputs. Conventions are the crate's: right-handed, +Y up,
// equirect u = atan2(d.z, d.x) / (2 pi) + 0.5, v = acos(d.y) / pi, v = 0 at the top row.
// This file is prepended to each entry-point file (WGSL has no includes), after the integer
// codes that src/gpu/codes.rs generates (STRATEGY_*, LIGHT_*, MATERIAL_*, MASKING_*, ...).

const PI: f32 = 3.14159265358979;
const TAU: f32 = 6.28318530717959;
const FRAC_1_PI: f32 = 0.318309886183791;
const UNIFORM_SPHERE_PDF: f32 = 0.0795774715459477;
// Mirror: sampling::warp::MIN_ALPHA
const MIN_ALPHA: f32 = 1e-4;

// Mirror: gpu::types::GpuParams (src/gpu/types.rs)
struct Params {
    origin_half_x: vec4f,
    forward_half_y: vec4f,
    right_width: vec4f,
    up_height: vec4f,
    // cos, sin of the env rotation, env scale, hide (1 = hidden from the camera)
    env: vec4f,
    // sphere count, has disk, max_depth, strategy (STRATEGY_*)
    counts: vec4u,
    // env width, env height, light table width, light table height
    dims: vec4u,
    // seed, first sample index of this pass, samples this pass, light kind (LIGHT_*)
    frame: vec4u,
    // disk centre xyz, radius^2
    disk: vec4f,
    // disk material index, env filter (ENV_FILTER_*), masking (MASKING_*), unused
    flags: vec4u,
    // sun count, unused x3
    sun_info: vec4u,
    suns: array<SunLight, MAX_SUNS>,
}

// Mirror: gpu::types::GpuSun (one trace::sun::Sun)
struct SunLight {
    // unit direction toward the sun (world), cos of the half-angle
    dir_cos: vec4f,
    // radiance rgb, density of sampling it (1 / solid angle)
    radiance_pdf: vec4f,
    // 1 - cos of the half-angle, unused x3
    one_minus_cos: vec4f,
}

// Mirror: gpu::types::GpuSphere
struct Sphere {
    center_radius: vec4f,
    material: vec4u,
}

// kind.x: MATERIAL_DIFFUSE (color = albedo), MATERIAL_GLOSSY or MATERIAL_MIRROR
// (color = f0); alpha in params.x. Mirror: gpu::types::GpuMaterial
struct Material {
    color: vec4f,
    params: vec4f,
    kind: vec4u,
}

// Mirror: gpu::light::GpuAliasBin
struct AliasBin {
    keep: f32,
    alias_index: u32,
    pmf: f32,
    alias_pmf: f32,
}

// Mirror: gpu::light::GpuLightRow
struct LightRow {
    cos_top: f32,
    cos_bottom: f32,
    inv_omega: f32,
    pad: f32,
}

// ---------------------------------------------------------------------------------------
// Random numbers: PCG (RXS-M-XS 32) per pixel and sample, seeded by hashing.

// GPU only: the GPU hashes (pixel, sample, seed) into a stateless stream; the CPU draws from
// PCG32 streams per pixel. Both are uniform; they are not meant to agree bit for bit.
fn pcg_hash(x: u32) -> u32 {
    let state = x * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

struct Rng {
    state: u32,
}

// GPU only: see pcg_hash.
fn rng_new(pixel: u32, sample_index: u32, seed: u32) -> Rng {
    return Rng(pcg_hash(pixel ^ pcg_hash(sample_index ^ pcg_hash(seed))));
}

// GPU only: see pcg_hash.
fn rng_next(rng: ptr<function, Rng>) -> f32 {
    (*rng).state = (*rng).state * 747796405u + 2891336453u;
    let s = (*rng).state;
    let word = ((s >> ((s >> 28u) + 4u)) ^ s) * 277803737u;
    // 24 bits: exactly representable, in [0, 1).
    return f32(((word >> 22u) ^ word) >> 8u) * (1.0 / 16777216.0);
}

// ---------------------------------------------------------------------------------------
// Mapping

// Mirror: mapping::equirect::atan_unit (odd minimax polynomial, |x| <= 1, error 2e-7 rad):
// the same polynomial on both sides, where GPU atan2 is only required to 4096 ulp.
fn atan_unit(x: f32) -> f32 {
    let x2 = x * x;
    return x * (0.9999993 + x2 * (-0.3332986 + x2 * (0.19946536 + x2 * (-0.13908534 + x2 * (0.09642003 + x2 * (-0.055909887 + x2 * (0.02186123 + x2 * -0.004054058)))))));
}

// Mirror: mapping::equirect::fast_atan2
fn fast_atan2(y: f32, x: f32) -> f32 {
    let ax = abs(x);
    let ay = abs(y);
    if (ax == 0.0 && ay == 0.0) {
        return select(0.0, PI, x < 0.0) * select(1.0, -1.0, y < 0.0);
    }
    var a: f32;
    if (ay <= ax) {
        a = atan_unit(ay / ax);
    } else {
        a = PI / 2.0 - atan_unit(ax / ay);
    }
    if (x < 0.0) {
        a = PI - a;
    }
    return select(a, -a, y < 0.0);
}

// Mirror: mapping::equirect::dir_to_uv_fast
fn dir_to_uv(d: vec3f) -> vec2f {
    let theta = fast_atan2(sqrt(d.x * d.x + d.z * d.z), d.y);
    var u = fast_atan2(d.z, d.x) * (0.5 * FRAC_1_PI) + 0.5;
    if (u >= 1.0) {
        u = u - 1.0;
    }
    return vec2f(max(u, 0.0), theta * FRAC_1_PI);
}

// Mirror: mapping::equirect::uv_to_dir
fn uv_to_dir(uv: vec2f) -> vec3f {
    let phi = (uv.x - 0.5) * TAU;
    let theta = clamp(uv.y, 0.0, 1.0) * PI;
    return vec3f(sin(theta) * cos(phi), cos(theta), sin(theta) * sin(phi));
}

// Cube faces (KTX2 order +X -X +Y -Y +Z -Z), face uv origin at the top-left texel.

// Face index and face uv of a direction. Mirror: mapping::cube::dir_to_face_uv
fn dir_to_face_uv(d: vec3f) -> vec3f {
    let a = abs(d);
    var face = 0u;
    var sc = 0.0;
    var tc = 0.0;
    var ma = 0.0;
    if (a.x >= a.y && a.x >= a.z) {
        ma = a.x;
        if (d.x >= 0.0) { face = 0u; sc = -d.z; tc = -d.y; } else { face = 1u; sc = d.z; tc = -d.y; }
    } else if (a.y >= a.z) {
        ma = a.y;
        if (d.y >= 0.0) { face = 2u; sc = d.x; tc = d.z; } else { face = 3u; sc = d.x; tc = -d.z; }
    } else {
        ma = a.z;
        if (d.z >= 0.0) { face = 4u; sc = d.x; tc = -d.y; } else { face = 5u; sc = -d.x; tc = -d.y; }
    }
    let inv = select(0.0, 1.0 / ma, ma > 0.0);
    return vec3f(f32(face), (sc * inv + 1.0) * 0.5, (tc * inv + 1.0) * 0.5);
}

// A point on face `face`'s plane (extended past its edges) at face coordinates (s, t) in
// [-1, 1]. Mirror: mapping::cube::face_st_to_cube_point
fn face_st_to_cube_point(face: u32, s: f32, t: f32) -> vec3f {
    switch face {
        case 0u: { return vec3f(1.0, -t, -s); }
        case 1u: { return vec3f(-1.0, -t, s); }
        case 2u: { return vec3f(s, 1.0, t); }
        case 3u: { return vec3f(s, -1.0, -t); }
        case 4u: { return vec3f(s, -t, 1.0); }
        default: { return vec3f(-s, -t, -1.0); }
    }
}

// Mirror: sampling::warp::frame (Duff et al. 2017): tangent and bitangent of n.
fn frame_t(n: vec3f) -> vec3f {
    let s = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    return vec3f(1.0 + s * n.x * n.x * a, s * b, -s * n.x);
}

// Mirror: sampling::warp::frame (the second axis).
fn frame_b(n: vec3f) -> vec3f {
    let s = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    return vec3f(b, s + n.y * n.y * a, -n.y);
}

// ---------------------------------------------------------------------------------------
// Warps

// Mirror: sampling::warp::sample_uniform_sphere
fn sample_uniform_sphere(u: vec2f) -> vec3f {
    let y = 1.0 - 2.0 * u.x;
    let r = sqrt(max(0.0, 1.0 - y * y));
    let phi = TAU * u.y;
    return vec3f(r * cos(phi), y, r * sin(phi));
}

// Mirror: sampling::warp::sample_concentric_disk
fn sample_concentric_disk(u: vec2f) -> vec2f {
    let o = 2.0 * u - vec2f(1.0);
    if (o.x == 0.0 && o.y == 0.0) {
        return vec2f(0.0);
    }
    var r: f32;
    var theta: f32;
    if (abs(o.x) > abs(o.y)) {
        r = o.x;
        theta = (PI / 4.0) * (o.y / o.x);
    } else {
        r = o.y;
        theta = PI / 2.0 - (PI / 4.0) * (o.x / o.y);
    }
    return vec2f(r * cos(theta), r * sin(theta));
}

// Mirror: sampling::warp::sample_cosine_hemisphere
fn sample_cosine_hemisphere(u: vec2f) -> vec3f {
    let d = sample_concentric_disk(u);
    let r = max(abs(2.0 * u.x - 1.0), abs(2.0 * u.y - 1.0));
    let z = sqrt(max(0.0, 1.0 - r * r));
    return vec3f(d.x, d.y, z);
}

// Mirror: sampling::warp::cosine_hemisphere_pdf
fn cosine_hemisphere_pdf(w: vec3f) -> f32 {
    return max(w.z, 0.0) * FRAC_1_PI;
}

// ---------------------------------------------------------------------------------------
// GGX

// Mirror: brdf::ggx::d
fn ggx_d(h: vec3f, alpha: f32) -> f32 {
    if (h.z <= 0.0) {
        return 0.0;
    }
    let a2 = alpha * alpha;
    let t = (h.x * h.x + h.y * h.y) + h.z * h.z * a2;
    return a2 / (PI * t * t);
}

// Mirror: brdf::ggx::lambda
fn ggx_lambda(w: vec3f, alpha: f32) -> f32 {
    let cos2 = w.z * w.z;
    if (cos2 <= 0.0) {
        return 1e30;
    }
    let tan2 = (w.x * w.x + w.y * w.y) / cos2;
    return 0.5 * (sqrt(1.0 + alpha * alpha * tan2) - 1.0);
}

// Mirror: brdf::ggx::g1
fn ggx_g1(w: vec3f, alpha: f32) -> f32 {
    if (w.z <= 0.0) {
        return 0.0;
    }
    return 1.0 / (1.0 + ggx_lambda(w, alpha));
}

// Mirror: brdf::ggx::Masking::g2 (masking: MASKING_*)
fn ggx_g2(l: vec3f, v: vec3f, alpha: f32, masking: u32) -> f32 {
    if (l.z <= 0.0 || v.z <= 0.0) {
        return 0.0;
    }
    if (masking == MASKING_HEIGHT_CORRELATED) {
        return 1.0 / (1.0 + ggx_lambda(l, alpha) + ggx_lambda(v, alpha));
    }
    if (masking == MASKING_KARIS) {
        let k = alpha * 0.5;
        return (l.z / (l.z * (1.0 - k) + k)) * (v.z / (v.z * (1.0 - k) + k));
    }
    // MASKING_SEPARABLE
    return ggx_g1(l, alpha) * ggx_g1(v, alpha);
}

// Mirror: sampling::warp::sample_ggx_vndf (Heitz 2018)
fn sample_ggx_vndf(v: vec3f, alpha_in: f32, u: vec2f) -> vec3f {
    let alpha = max(alpha_in, MIN_ALPHA);
    var vh = vec3f(alpha * v.x, alpha * v.y, max(v.z, 0.0));
    let len_vh = length(vh);
    vh = select(vec3f(0.0, 0.0, 1.0), vh / len_vh, len_vh > 0.0);
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = select(vec3f(1.0, 0.0, 0.0), vec3f(-vh.y, vh.x, 0.0) / sqrt(lensq), lensq > 0.0);
    let t2 = cross(vh, t1);
    let r = sqrt(u.x);
    let phi = TAU * u.y;
    let p1 = r * cos(phi);
    var p2 = r * sin(phi);
    let s = 0.5 * (1.0 + vh.z);
    p2 = (1.0 - s) * sqrt(max(0.0, 1.0 - p1 * p1)) + s * p2;
    let nh = p1 * t1 + p2 * t2 + sqrt(max(0.0, 1.0 - p1 * p1 - p2 * p2)) * vh;
    return normalize(vec3f(alpha * nh.x, alpha * nh.y, max(nh.z, 1e-7)));
}

// Mirror: sampling::warp::ggx_vndf_pdf
fn ggx_vndf_pdf(v: vec3f, h: vec3f, alpha_in: f32) -> f32 {
    if (v.z <= 0.0) {
        return 0.0;
    }
    let alpha = max(alpha_in, MIN_ALPHA);
    return ggx_g1(v, alpha) * max(dot(v, h), 0.0) * ggx_d(h, alpha) / v.z;
}

// Mirror: sampling::warp::reflect
fn reflect_about(v: vec3f, h: vec3f) -> vec3f {
    return 2.0 * dot(v, h) * h - v;
}

// Mirror: sampling::warp::half_to_reflected_pdf
fn half_to_reflected_pdf(pdf_h: f32, v: vec3f, h: vec3f) -> f32 {
    let vh = abs(dot(v, h));
    return select(0.0, pdf_h / (4.0 * vh), vh > 0.0);
}

// Mirror: trace::material::fresnel_schlick_rgb
fn fresnel_schlick_rgb(f0: vec3f, cos_theta: f32) -> vec3f {
    let m = clamp(1.0 - cos_theta, 0.0, 1.0);
    let m2 = m * m;
    return f0 + (vec3f(1.0) - f0) * (m2 * m2 * m);
}

// Mirror: trace::material::power_heuristic (f32 here: densities are squared after scaling by
// the larger one, so a sun's 1e8 cannot overflow)
fn power_heuristic(p_this: f32, p_other: f32) -> f32 {
    let m = max(p_this, p_other);
    if (!(m > 0.0)) {
        return 0.0;
    }
    let a = p_this / m;
    let b = p_other / m;
    return (a * a) / (a * a + b * b);
}

// ---------------------------------------------------------------------------------------
// Scene bindings (group 0, shared by every pipeline)

// The same buffer twice: static values through the uniform binding, the camera and the
// per-dispatch frame through the storage one. Mesa's lavapipe inlines uniform values used in
// control flow and compiles a shader variant per set of values: a camera or a sample index read
// from the uniform made every orbit step compile the trace and split-sum shaders again
// (0.4-0.6 s each), while inlined scene constants (sphere count, depth) make it faster.
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> spheres: array<Sphere>;
@group(0) @binding(2) var<storage, read> materials: array<Material>;
@group(0) @binding(3) var env_map: texture_2d<f32>;
@group(0) @binding(4) var<storage, read> light_rows_alias: array<AliasBin>;
@group(0) @binding(5) var<storage, read> light_bins: array<AliasBin>;
@group(0) @binding(6) var<storage, read> light_rows: array<LightRow>;
@group(0) @binding(7) var<storage, read> view: Params;

// ---------------------------------------------------------------------------------------
// Environment light

// World direction to the map's frame (undo env.rotation_y_deg). Mirror: trace::env::EnvLight::to_local
fn env_to_local(d: vec3f) -> vec3f {
    let c = params.env.x;
    let s = params.env.y;
    return vec3f(c * d.x - s * d.z, d.y, s * d.x + c * d.z);
}

// Mirror: trace::env::EnvLight::to_world
fn env_to_world(d: vec3f) -> vec3f {
    let c = params.env.x;
    let s = params.env.y;
    return vec3f(c * d.x + s * d.z, d.y, -s * d.x + c * d.z);
}

// GPU only: a texel fetch (the CPU reads `HdrImage::get`).
fn env_texel(x: u32, y: u32) -> vec3f {
    return textureLoad(env_map, vec2u(x, y), 0).xyz;
}

// Radiance from world direction d: bilinear (periodic in u, clamped at the poles) or nearest.
// The map is uploaded sanitized and scaled. Mirror: trace::env::EnvLight::eval
fn env_eval(d: vec3f) -> vec3f {
    let local = env_to_local(d);
    let w = params.dims.x;
    let h = params.dims.y;
    let uv = dir_to_uv(local);
    // ENV_FILTER_NEAREST or ENV_FILTER_BILINEAR.
    if (params.flags.y == ENV_FILTER_NEAREST) {
        let x = min(u32(uv.x * f32(w)), w - 1u);
        let y = min(u32(uv.y * f32(h)), h - 1u);
        return env_texel(x, y);
    }
    let px = uv.x * f32(w) - 0.5;
    let py = uv.y * f32(h) - 0.5;
    let xf = floor(px);
    let yf = floor(py);
    let fx = px - xf;
    let fy = py - yf;
    let xi = i32(xf);
    let yi = i32(yf);
    let x0 = select(min(u32(max(xi, 0)), w - 1u), w - 1u, xi < 0);
    let x1 = select(x0 + 1u, 0u, x0 + 1u == w);
    let y0 = u32(clamp(yi, 0, i32(h) - 1));
    let y1 = u32(clamp(yi + 1, 0, i32(h) - 1));
    let top = mix(env_texel(x0, y0), env_texel(x1, y0), fx);
    let bottom = mix(env_texel(x0, y1), env_texel(x1, y1), fx);
    return mix(top, bottom, fy);
}

// Returns (index, pmf). Mirror: gpu::light::alias_draw
fn alias_draw_rows(n: u32, u_index: f32, u_coin: f32) -> vec2f {
    let i = min(u32(u_index * f32(n)), n - 1u);
    let b = light_rows_alias[i];
    if (u_coin < b.keep) {
        return vec2f(f32(i), b.pmf);
    }
    return vec2f(f32(b.alias_index), b.alias_pmf);
}

// Mirror: gpu::light::alias_draw (the per-row tables).
fn alias_draw_bins(offset: u32, n: u32, u_index: f32, u_coin: f32) -> vec2f {
    let i = min(u32(u_index * f32(n)), n - 1u);
    let b = light_bins[offset + i];
    if (u_coin < b.keep) {
        return vec2f(f32(i), b.pmf);
    }
    return vec2f(f32(b.alias_index), b.alias_pmf);
}

// Mirror: gpu::light::linear_inverse
fn linear_inverse(a: f32, c: f32, t: f32) -> f32 {
    let denom = a + sqrt(max(a * a + t * (c * c - a * a), 0.0));
    var y = t;
    if (denom > 0.0) {
        y = t * (a + c) / denom;
    }
    return clamp(y, 0.0, 0.99999994);
}

// LIGHT_BILINEAR: the buffers' fields as gpu::light documents them (rows_alias: bands;
// light_bins[r * W + i].pmf: vertex value; light_rows[r]: v, sin(theta), row total, 1 / (Z 2 pi^2)).
// Mirror: gpu::light::bilinear_light_pdf
fn bilinear_light_pdf(d: vec3f) -> f32 {
    let w = params.dims.z;
    let h = params.dims.w;
    let sin_t = sqrt(d.x * d.x + d.z * d.z);
    if (!(sin_t > 0.0)) {
        return 0.0;
    }
    let uv = dir_to_uv(d);
    let px = uv.x * f32(w) - 0.5;
    let xf = floor(px);
    let fx = px - xf;
    var x0 = w - 1u;
    if (xf >= 0.0) {
        x0 = min(u32(xf), w - 1u);
    }
    let x1 = select(x0 + 1u, 0u, x0 + 1u == w);
    let vh = clamp(uv.y, 0.0, 1.0) * f32(h);
    var band = 0u;
    var y = 2.0 * vh;
    if (vh >= f32(h) - 0.5) {
        band = h;
        y = min(2.0 * (vh - (f32(h) - 0.5)), 1.0);
    } else if (vh >= 0.5) {
        let s = vh - 0.5;
        let r = min(u32(s), h - 2u);
        band = r + 1u;
        y = clamp(s - f32(r), 0.0, 1.0);
    }
    let a0 = light_bins[band * w + x0].pmf;
    let a1 = light_bins[band * w + x1].pmf;
    let b0 = light_bins[(band + 1u) * w + x0].pmf;
    let b1 = light_bins[(band + 1u) * w + x1].pmf;
    let top = a0 + fx * (a1 - a0);
    let bottom = b0 + fx * (b1 - b0);
    let value = top + y * (bottom - top);
    if (value > 0.0) {
        return value * light_rows[0].pad / sin_t;
    }
    return 0.0;
}

// Mirror: gpu::light::bilinear_light_sample
fn bilinear_light_sample(u0: vec2f, u1: vec2f, u2: vec2f) -> vec4f {
    let w = params.dims.z;
    let h = params.dims.w;
    let b = u32(alias_draw_rows(h + 1u, u0.x, u0.y).x);
    let ra = light_rows[b].inv_omega;
    let rc = light_rows[b + 1u].inv_omega;
    let y = linear_inverse(ra, rc, u1.x);
    let wa = (1.0 - y) * ra;
    let wc = y * rc;
    if (!(wa + wc > 0.0)) {
        return vec4f(0.0, 1.0, 0.0, 0.0);
    }
    let row = select(b + 1u, b, u1.y * (wa + wc) < wa);
    let cell = u32(alias_draw_bins(row * w, w, u2.x, u2.y).x);
    let scaled = u2.x * f32(w);
    let frac = scaled - floor(scaled);
    let f0 = light_bins[row * w + cell].pmf;
    let f1 = light_bins[row * w + select(cell + 1u, 0u, cell + 1u == w)].pmf;
    let fx = linear_inverse(f0, f1, frac);
    let v0 = light_rows[b].cos_top;
    let v1 = light_rows[b + 1u].cos_top;
    let theta = (v0 + y * (v1 - v0)) * PI;
    let phi = ((f32(cell) + 0.5 + fx) / f32(w) - 0.5) * TAU;
    let d = vec3f(sin(theta) * cos(phi), cos(theta), sin(theta) * sin(phi));
    return vec4f(d, bilinear_light_pdf(d));
}

// A direction in the map's frame and its pdf (xyz, w). Mirror: gpu::light::light_sample
fn light_sample(u0: vec2f, u1: vec2f, u2: vec2f) -> vec4f {
    let kind = params.frame.w;
    if (kind == LIGHT_NONE) {
        return vec4f(0.0, 1.0, 0.0, 0.0);
    }
    if (kind == LIGHT_BILINEAR) {
        return bilinear_light_sample(u0, u1, u2);
    }
    if (kind == LIGHT_UNIFORM) {
        return vec4f(sample_uniform_sphere(u2), UNIFORM_SPHERE_PDF);
    }
    // LIGHT_TABLE: a row, a texel in it, a direction uniform in the texel's solid angle.
    let lw = params.dims.z;
    let lh = params.dims.w;
    let ry = alias_draw_rows(lh, u0.x, u0.y);
    let y = u32(ry.x);
    let cx = alias_draw_bins(y * lw, lw, u1.x, u1.y);
    let x = u32(cx.x);
    let row = light_rows[y];
    let phi = (f32(x) + u2.x) * (TAU / f32(lw)) - PI;
    let cos_t = clamp(row.cos_top - u2.y * (row.cos_top - row.cos_bottom), -1.0, 1.0);
    let sin_t = sqrt(max(0.0, 1.0 - cos_t * cos_t));
    let d = vec3f(sin_t * cos(phi), cos_t, sin_t * sin(phi));
    return vec4f(d, ry.y * cx.y * row.inv_omega);
}

// Mirror: gpu::light::light_pdf
fn light_pdf(d: vec3f) -> f32 {
    let kind = params.frame.w;
    if (kind == LIGHT_NONE) {
        return 0.0;
    }
    if (kind == LIGHT_UNIFORM) {
        return UNIFORM_SPHERE_PDF;
    }
    if (kind == LIGHT_BILINEAR) {
        return bilinear_light_pdf(d);
    }
    // LIGHT_TABLE
    let lw = params.dims.z;
    let lh = params.dims.w;
    let uv = dir_to_uv(d);
    let x = min(u32(uv.x * f32(lw)), lw - 1u);
    let y = min(u32(uv.y * f32(lh)), lh - 1u);
    return light_rows_alias[y].pmf * light_bins[y * lw + x].pmf * light_rows[y].inv_omega;
}

// ---------------------------------------------------------------------------------------
// Sun lights (disks at infinity, each sampled uniformly in its cone)

// Mirror: trace::sun::Sun::contains (compared on 1 - cos through the chord)
fn sun_contains(k: u32, d: vec3f) -> bool {
    let c = d - params.suns[k].dir_cos.xyz;
    return 0.5 * dot(c, c) <= params.suns[k].one_minus_cos.x;
}

// Mirror: trace::sun::Sun::sample
fn sun_sample(k: u32, u: vec2f) -> vec3f {
    let c = params.suns[k].dir_cos.xyz;
    let one_minus = u.x * params.suns[k].one_minus_cos.x;
    let cos_t = 1.0 - one_minus;
    let sin_t = sqrt(max(one_minus * (2.0 - one_minus), 0.0));
    let phi = TAU * u.y;
    return normalize(frame_t(c) * (sin_t * cos(phi)) + frame_b(c) * (sin_t * sin(phi)) + c * cos_t);
}

// Mirror: trace::sun::SunLights::eval
fn suns_eval(d: vec3f) -> vec3f {
    var l = vec3f(0.0);
    for (var k = 0u; k < params.sun_info.x; k = k + 1u) {
        if (sun_contains(k, d)) {
            l = l + params.suns[k].radiance_pdf.xyz;
        }
    }
    return l;
}

// Mirror: trace::sun::SunLights::eval_weighted (each sun by the power heuristic against pdf_bsdf)
fn suns_eval_mis(d: vec3f, pdf_bsdf: f32) -> vec3f {
    var l = vec3f(0.0);
    for (var k = 0u; k < params.sun_info.x; k = k + 1u) {
        if (sun_contains(k, d)) {
            l = l + params.suns[k].radiance_pdf.xyz * power_heuristic(pdf_bsdf, params.suns[k].radiance_pdf.w);
        }
    }
    return l;
}

// ---------------------------------------------------------------------------------------
// Geometry

struct Hit {
    t: f32,
    point: vec3f,
    normal: vec3f,
    material: u32,
    found: bool,
}

// Mirror: trace::geometry::sphere_t (Haines et al., Ray Tracing Gems ch. 7)
fn sphere_t(center: vec3f, radius: f32, o: vec3f, d: vec3f, t_max: f32) -> f32 {
    let f = o - center;
    let b = -dot(f, d);
    let closest = f + b * d;
    let r2 = radius * radius;
    let disc = r2 - dot(closest, closest);
    if (disc < 0.0) {
        return -1.0;
    }
    let c = dot(f, f) - r2;
    let q = b + select(-1.0, 1.0, b >= 0.0) * sqrt(disc);
    var t0 = 0.0;
    var t1 = 0.0;
    if (q != 0.0) {
        t0 = c / q;
        t1 = q;
    }
    let near = min(t0, t1);
    let far = max(t0, t1);
    let t = select(far, near, near > 0.0);
    if (t > 0.0 && t < t_max) {
        return t;
    }
    return -1.0;
}

// Mirror: trace::geometry::disk_t
fn disk_t(o: vec3f, d: vec3f, t_max: f32) -> f32 {
    if (params.counts.y == 0u || abs(d.y) < 1e-12) {
        return -1.0;
    }
    let t = (params.disk.y - o.y) / d.y;
    if (!(t > 0.0 && t < t_max)) {
        return -1.0;
    }
    let p = o + t * d;
    let dx = p.x - params.disk.x;
    let dz = p.z - params.disk.z;
    return select(-1.0, t, dx * dx + dz * dz <= params.disk.w);
}

// Mirror: trace::geometry::Geometry::intersect
fn intersect(o: vec3f, d: vec3f) -> Hit {
    var best = 3.4e38;
    var index = 0u;
    var is_disk = false;
    var found = false;
    for (var i = 0u; i < params.counts.x; i = i + 1u) {
        let s = spheres[i];
        let t = sphere_t(s.center_radius.xyz, s.center_radius.w, o, d, best);
        if (t > 0.0) {
            best = t;
            index = i;
            found = true;
        }
    }
    let td = disk_t(o, d, best);
    if (td > 0.0) {
        best = td;
        is_disk = true;
        found = true;
    }
    var hit: Hit;
    hit.found = found;
    hit.t = best;
    if (!found) {
        return hit;
    }
    let p = o + best * d;
    if (is_disk) {
        hit.point = vec3f(p.x, params.disk.y, p.z);
        hit.normal = vec3f(0.0, 1.0, 0.0);
        hit.material = params.flags.x;
    } else {
        let s = spheres[index];
        let v = p - s.center_radius.xyz;
        let len_v = length(v);
        hit.normal = select(vec3f(0.0, 1.0, 0.0), v / len_v, len_v > 0.0);
        hit.point = s.center_radius.xyz + hit.normal * s.center_radius.w;
        hit.material = s.material.x;
    }
    return hit;
}

// Mirror: trace::geometry::Geometry::occluded
fn occluded(o: vec3f, d: vec3f) -> bool {
    for (var i = 0u; i < params.counts.x; i = i + 1u) {
        let s = spheres[i];
        if (sphere_t(s.center_radius.xyz, s.center_radius.w, o, d, 3.4e38) > 0.0) {
            return true;
        }
    }
    return disk_t(o, d, 3.4e38) > 0.0;
}

// Mirror: trace::geometry::offset_origin
fn offset_origin(p: vec3f, n: vec3f, d: vec3f) -> vec3f {
    let a = abs(p);
    let eps = 1e-4 * max(max(max(a.x, a.y), a.z), 1.0);
    return select(p - n * eps, p + n * eps, dot(d, n) >= 0.0);
}

// Mirror: trace::render::Camera::ray (returns the direction; the origin is view.origin_half_x.xyz)
fn camera_dir(px: f32, py: f32) -> vec3f {
    let sx = (2.0 * px / params.right_width.w - 1.0) * params.origin_half_x.w;
    let sy = (1.0 - 2.0 * py / params.up_height.w) * params.forward_half_y.w;
    return normalize(view.forward_half_y.xyz + sx * view.right_width.xyz + sy * view.up_height.xyz);
}

// ---------------------------------------------------------------------------------------
// BSDFs in the local frame (normal +Z). Mirror: trace::material::Bsdf

// f(wo, wi) cos(theta_i). Mirror: trace::material::Bsdf::eval
fn bsdf_eval(m: Material, wo: vec3f, wi: vec3f) -> vec3f {
    if (wo.z <= 0.0 || wi.z <= 0.0) {
        return vec3f(0.0);
    }
    if (m.kind.x == MATERIAL_DIFFUSE) {
        return m.color.xyz * (FRAC_1_PI * wi.z);
    }
    if (m.kind.x == MATERIAL_GLOSSY) {
        let hs = wo + wi;
        let len_h = length(hs);
        if (!(len_h > 0.0)) {
            return vec3f(0.0);
        }
        let h = hs / len_h;
        let alpha = m.params.x;
        let value = fresnel_schlick_rgb(m.color.xyz, dot(wo, h)) * (ggx_d(h, alpha) * ggx_g2(wi, wo, alpha, params.flags.z) / (4.0 * wo.z));
        return value;
    }
    return vec3f(0.0);
}

// Mirror: trace::material::Bsdf::pdf
fn bsdf_pdf(m: Material, wo: vec3f, wi: vec3f) -> f32 {
    if (wo.z <= 0.0 || wi.z <= 0.0) {
        return 0.0;
    }
    if (m.kind.x == MATERIAL_DIFFUSE) {
        return cosine_hemisphere_pdf(wi);
    }
    if (m.kind.x == MATERIAL_GLOSSY) {
        let hs = wo + wi;
        let len_h = length(hs);
        if (!(len_h > 0.0)) {
            return 0.0;
        }
        let h = hs / len_h;
        return half_to_reflected_pdf(ggx_vndf_pdf(wo, h, m.params.x), wo, h);
    }
    return 0.0;
}

struct BsdfSample {
    wi: vec3f,
    weight: vec3f,
    pdf: f32,
    delta: bool,
    valid: bool,
}

// Mirror: trace::material::Bsdf::sample
fn bsdf_sample(m: Material, wo: vec3f, u: vec2f) -> BsdfSample {
    var s: BsdfSample;
    s.valid = false;
    s.delta = false;
    if (wo.z <= 0.0) {
        return s;
    }
    if (m.kind.x == MATERIAL_DIFFUSE) {
        s.wi = sample_cosine_hemisphere(u);
        s.pdf = cosine_hemisphere_pdf(s.wi);
        s.weight = m.color.xyz;
        s.valid = s.wi.z > 0.0 && s.pdf > 0.0;
        return s;
    }
    if (m.kind.x == MATERIAL_GLOSSY) {
        let alpha = m.params.x;
        let h = sample_ggx_vndf(wo, alpha, u);
        let wi = reflect_about(wo, h);
        if (wi.z <= 0.0) {
            return s;
        }
        let pdf = half_to_reflected_pdf(ggx_vndf_pdf(wo, h, alpha), wo, h);
        let g1 = ggx_g1(wo, alpha);
        if (!(pdf > 0.0 && pdf < 3.4e38 && g1 > 0.0)) {
            return s;
        }
        s.wi = wi;
        s.pdf = pdf;
        s.weight = fresnel_schlick_rgb(m.color.xyz, dot(wo, h)) * (ggx_g2(wi, wo, alpha, params.flags.z) / g1);
        s.valid = true;
        return s;
    }
    s.wi = vec3f(-wo.x, -wo.y, wo.z);
    s.weight = fresnel_schlick_rgb(m.color.xyz, wo.z);
    s.pdf = 0.0;
    s.delta = true;
    s.valid = true;
    return s;
}
