// Split-sum shading pass: each camera hit shaded by the baked products (prefiltered specular
// mips, BRDF LUT, irradiance cube), no visibility or interreflection. Writes the same
// accumulation format as trace.wgsl. Mirror: trace::render::Tracer::split_sum_radiance and
// trace::split_sum::SplitSum (src/trace/split_sum.rs).

struct SplitParams {
    // specular mip count, specular face edge at mip 0, irradiance face edge, LUT size
    sizes: vec4u,
}

@group(1) @binding(0) var accum_in: texture_2d<f32>;
@group(1) @binding(1) var accum_out: texture_storage_2d<rgba32float, write>;
@group(1) @binding(2) var<uniform> split: SplitParams;
// Cube strips (+X -X +Y -Y +Z -Z left to right), specular with one texture mip per bake mip.
@group(1) @binding(3) var specular: texture_2d<f32>;
@group(1) @binding(4) var irradiance: texture_2d<f32>;
@group(1) @binding(5) var lut: texture_2d<f32>;

// GPU only: a clamped texel fetch from the strip textures (the CPU indexes `HdrImage`).
fn strip_texel(which: u32, level: u32, face: u32, i: i32, j: i32, n: u32) -> vec3f {
    let ci = u32(clamp(i, 0, i32(n) - 1));
    let cj = u32(clamp(j, 0, i32(n) - 1));
    let p = vec2u(face * n + ci, cj);
    if (which == 0u) {
        // An i32 level: naga's GLSL output passes a u32 level on to textureSize(sampler2D, uint),
        // which GL drivers reject (seen on Mesa llvmpipe through wgpu's GL backend).
        return textureLoad(specular, p, i32(level)).xyz;
    }
    return textureLoad(irradiance, p, 0).xyz;
}

// Texel (i, j) of face `face`, read across an edge from the neighbouring face as seamless cube
// filtering does; w = 0 where both coordinates are off the face (a cube corner). GPU only: the
// CPU's twin is the `texel` closure inside mapping::resample::sample_seamless_bilinear.
fn seamless_texel(which: u32, level: u32, face: u32, i: i32, j: i32, n: u32) -> vec4f {
    let ni = i32(n);
    let inside_i = i >= 0 && i < ni;
    let inside_j = j >= 0 && j < ni;
    if (inside_i && inside_j) {
        return vec4f(strip_texel(which, level, face, i, j, n), 1.0);
    }
    if (!inside_i && !inside_j) {
        return vec4f(0.0);
    }
    let s = 2.0 * (f32(i) + 0.5) / f32(n) - 1.0;
    let t = 2.0 * (f32(j) + 0.5) / f32(n) - 1.0;
    let g = dir_to_face_uv(face_st_to_cube_point(face, s, t));
    let k = vec2i(floor(g.yz * f32(n)));
    return vec4f(strip_texel(which, level, u32(g.x), k.x, k.y, n), 1.0);
}

// Seamless bilinear read (as GPUs filter cube maps with seamless filtering on, the way an engine
// reads the bake): taps off the face read the neighbouring face, a tap off two edges at once is
// the mean of the other three. Mirror: mapping::resample::sample_seamless_bilinear
fn seamless_cube_bilinear(which: u32, level: u32, n: u32, d: vec3f) -> vec3f {
    let f = dir_to_face_uv(d);
    let face = u32(f.x);
    let px = f.y * f32(n) - 0.5;
    let py = f.z * f32(n) - 0.5;
    let x0 = floor(px);
    let y0 = floor(py);
    let fx = px - x0;
    let fy = py - y0;
    let i = i32(x0);
    let j = i32(y0);
    var a = seamless_texel(which, level, face, i, j, n);
    var b = seamless_texel(which, level, face, i + 1, j, n);
    var c = seamless_texel(which, level, face, i, j + 1, n);
    var e = seamless_texel(which, level, face, i + 1, j + 1, n);
    let corner = (a.xyz + b.xyz + c.xyz + e.xyz) / 3.0;
    if (a.w == 0.0) { a = vec4f(corner, 1.0); }
    if (b.w == 0.0) { b = vec4f(corner, 1.0); }
    if (c.w == 0.0) { c = vec4f(corner, 1.0); }
    if (e.w == 0.0) { e = vec4f(corner, 1.0); }
    return mix(mix(a.xyz, b.xyz, fx), mix(c.xyz, e.xyz, fx), fy);
}

// Mirror: trace::split_sum::SplitSum::specular
fn prefiltered(r: vec3f, roughness: f32) -> vec3f {
    let m = split.sizes.x;
    if (m <= 1u) {
        return seamless_cube_bilinear(0u, 0u, split.sizes.y, r);
    }
    let pos = clamp(roughness, 0.0, 1.0) * f32(m - 1u);
    let lo = min(u32(floor(pos)), m - 1u);
    let hi = min(lo + 1u, m - 1u);
    let t = pos - f32(lo);
    let a = seamless_cube_bilinear(0u, lo, max(split.sizes.y >> lo, 1u), r);
    if (t == 0.0 || lo == hi) {
        return a;
    }
    return mix(a, seamless_cube_bilinear(0u, hi, max(split.sizes.y >> hi, 1u), r), t);
}

// (scale, bias) at (n.v, roughness), bilinear between texel centres. Mirror: bake::brdf_lut::BrdfLut::lookup
fn lut_lookup(n_dot_v: f32, roughness: f32) -> vec2f {
    let size = split.sizes.w;
    let n = f32(size);
    let x = clamp(clamp(n_dot_v, 0.0, 1.0) * n - 0.5, 0.0, n - 1.0);
    let y = clamp(clamp(roughness, 0.0, 1.0) * n - 0.5, 0.0, n - 1.0);
    let x0 = u32(floor(x));
    let y0 = u32(floor(y));
    let x1 = min(x0 + 1u, size - 1u);
    let y1 = min(y0 + 1u, size - 1u);
    let fx = x - f32(x0);
    let fy = y - f32(y0);
    let t0 = mix(textureLoad(lut, vec2u(x0, y0), 0).xy, textureLoad(lut, vec2u(x1, y0), 0).xy, fx);
    let t1 = mix(textureLoad(lut, vec2u(x0, y1), 0).xy, textureLoad(lut, vec2u(x1, y1), 0).xy, fx);
    return mix(t0, t1, fy);
}

// Mirror: trace::render::Tracer::split_sum_radiance
fn split_sum_radiance(o: vec3f, d: vec3f) -> vec3f {
    let hit = intersect(o, d);
    if (!hit.found) {
        return select(env_eval(d) + suns_eval(d), vec3f(0.0), params.env.w > 0.5);
    }
    let n = hit.normal;
    let wo = -d;
    let n_dot_v = dot(wo, n);
    if (params.counts.z < 2u || n_dot_v <= 0.0) {
        return vec3f(0.0);
    }
    let local_n = env_to_local(n);
    let r = env_to_local(2.0 * n_dot_v * n - wo);
    let m = materials[hit.material];
    var value = vec3f(0.0);
    if (m.kind.x == MATERIAL_DIFFUSE) {
        value = m.color.xyz * seamless_cube_bilinear(1u, 0u, split.sizes.z, local_n) * FRAC_1_PI;
    } else {
        let roughness = select(sqrt(m.params.x), 0.0, m.kind.x == MATERIAL_MIRROR);
        let sb = lut_lookup(n_dot_v, roughness);
        value = prefiltered(r, roughness) * (m.color.xyz * sb.x + vec3f(sb.y));
    }
    return value * params.env.z;
}

@compute @workgroup_size(8, 8, 1)
fn split_sum_main(@builtin(global_invocation_id) gid: vec3u) {
    let w = u32(params.right_width.w);
    let h = u32(params.up_height.w);
    if (gid.x >= w || gid.y >= h) {
        return;
    }
    let pixel = gid.y * w + gid.x;
    var acc = textureLoad(accum_in, vec2u(gid.x, gid.y), 0);
    if (view.frame.y == 0u) {
        acc = vec4f(0.0);
    }
    var added = vec3f(0.0);
    for (var k = 0u; k < view.frame.z; k = k + 1u) {
        var rng = rng_new(pixel, view.frame.y + k, view.frame.x);
        let px = f32(gid.x) + rng_next(&rng);
        let py = f32(gid.y) + rng_next(&rng);
        added = added + split_sum_radiance(view.origin_half_x.xyz, camera_dir(px, py));
    }
    textureStore(accum_out, vec2u(gid.x, gid.y), vec4f(acc.xyz + added, acc.w + f32(view.frame.z)));
}
