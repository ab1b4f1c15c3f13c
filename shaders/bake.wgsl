// Bake passes (src/gpu/bake.rs drives them; bake::device::BakeDevice is the contract):
// - bake_mip0_main: the source's rest (the source less its hot excess) averaged over each texel
//   of a cube strip (k x k sub-points per cube texel, each weighted by its solid angle); the
//   host adds the few hot texels, splatted exactly.
// - bake_level_main: per output texel of a strip, the GGX (or cosine) sum over texel sets the
//   CPU prepared (bake::prefilter::LevelFilter): the hot set, then the rest's one set or its
//   near-far cells (a cell near the tile adds its fine texels, a far one its coarse texel).
//   One workgroup is one 16 x 16 tile of outputs, the tile the CPU's near-far gathers for.
// - bake_lut_main: the split-sum BRDF LUT (bake::brdf_lut::integrate).
// Texel sets are two vec4 per texel: (direction, solid angle), (radiance x solid angle, 0).
// Sums run in blocks of SUM_BLOCK terms added into a second f32 sum, so no single-precision
// sum runs over more than a few hundred terms (the CPU adds its blocks into f64).

struct BakeParams {
    // mip0: face edge, source width, source height, sub-points per cube texel side.
    // level: face edge, first tile row of this dispatch, rest mode (0 one set, 1 near-far),
    //        kernel (0 GGX, 1 cosine). lut: size, samples, masking code, first row.
    sizes: vec4u,
    // level: hot offset, hot count, rest offset (near-far: of the fine texels), rest count
    //        (near-far: cells). mip0: source layout (0 equirect, 1 cube strip), the band's
    //        first and end source rows, 1 for the first band. lut: end row.
    ranges: vec4u,
    // level: coarse offset (near-far), tiles across, outer offset, outer cells.
    more: vec4u,
    // level: (a2 - 1) / 2, the hot part's factor a2 / pi / (4 W(alpha)), 0, 0.
    // mip0: the hot threshold (luminance; above 3e38 when nothing is hot).
    values: vec4f,
}

const TILE: u32 = 16u;
const SUM_BLOCK: u32 = 256u;
const MODE_NEAR_FAR: u32 = 1u;
const KERNEL_COSINE: u32 = 1u;

@group(1) @binding(0) var<uniform> bake: BakeParams;
@group(1) @binding(1) var<storage, read> source: array<f32>;
@group(1) @binding(2) var<storage, read_write> mip0_out: array<vec4f>;
@group(1) @binding(3) var<storage, read> texels: array<vec4f>;
@group(1) @binding(4) var<storage, read> cell_dirs: array<vec4f>;
@group(1) @binding(5) var<storage, read> cell_ranges: array<vec2u>;
@group(1) @binding(6) var<storage, read> tiles: array<vec4f>;
@group(1) @binding(7) var<storage, read_write> level_out: array<vec4f>;
@group(1) @binding(8) var<storage, read_write> lut_out: array<vec4f>;

// The direction of texel (x, y) of a strip of `face`-texel faces. Mirror: mapping::cube::face_uv_to_dir
fn strip_texel_dir(x: u32, y: u32, face: u32) -> vec3f {
    let f = x / face;
    let i = x - f * face;
    let s = 2.0 * (f32(i) + 0.5) / f32(face) - 1.0;
    let t = 2.0 * (f32(y) + 0.5) / f32(face) - 1.0;
    return normalize(face_st_to_cube_point(f, s, t));
}

// The hot excess of a texel: c (1 - T / Y) above the threshold T. Mirror: bake::split::hot_excess
fn hot_excess(c: vec3f, threshold: f32) -> vec3f {
    let y = dot(c, vec3f(0.2126, 0.7152, 0.0722));
    if (y > threshold) {
        return c * (1.0 - threshold / y);
    }
    return vec3f(0.0);
}

// GPU only: the source texel holding direction d and 1, or 0 where it is outside this band of
// rows (the CPU splats source texels instead).
fn source_texel(d: vec3f) -> vec4f {
    let w = bake.sizes.y;
    let h = bake.sizes.z;
    var x = 0u;
    var y = 0u;
    if (bake.ranges.x == 0u) {
        let uv = dir_to_uv(d);
        x = min(u32(uv.x * f32(w)), w - 1u);
        y = min(u32(uv.y * f32(h)), h - 1u);
    } else {
        let g = dir_to_face_uv(d);
        let fs = h;
        x = u32(g.x) * fs + min(u32(g.y * f32(fs)), fs - 1u);
        y = min(u32(g.z * f32(fs)), fs - 1u);
    }
    if (y < bake.ranges.y || y >= bake.ranges.z) {
        return vec4f(0.0);
    }
    let k = 3u * ((y - bake.ranges.y) * w + x);
    return vec4f(source[k], source[k + 1u], source[k + 2u], 1.0);
}

// GPU only: a gather of k x k sub-points per cube texel, each weighted by its solid angle
// (1 / r^3 on the face plane), where the CPU splats the source's sub-texels
// (mapping::resample::splat_pair_to_cube_strip): a gather needs no float atomics. It gathers
// the rest only (each texel less its hot excess): the rest is bounded by the split's
// threshold, so a few sub-points per source texel average it well, while a one-texel sun
// would be weighed by how many sub-points happen to fall in it. Writes (sum rest w, sum w),
// added over the bands of source rows; the host divides.
@compute @workgroup_size(8, 8, 1)
fn bake_mip0_main(@builtin(global_invocation_id) gid: vec3u) {
    let n = bake.sizes.x;
    if (gid.x >= 6u * n || gid.y >= n) {
        return;
    }
    let f = gid.x / n;
    let i = gid.x - f * n;
    let k = bake.sizes.w;
    let o = gid.y * 6u * n + gid.x;
    var acc = vec4f(0.0);
    if (bake.ranges.w == 0u) {
        acc = mip0_out[o];
    }
    for (var sy = 0u; sy < k; sy = sy + 1u) {
        for (var sx = 0u; sx < k; sx = sx + 1u) {
            let s = 2.0 * (f32(i) + (f32(sx) + 0.5) / f32(k)) / f32(n) - 1.0;
            let t = 2.0 * (f32(gid.y) + (f32(sy) + 0.5) / f32(k)) / f32(n) - 1.0;
            let p = face_st_to_cube_point(f, s, t);
            let r2 = dot(p, p);
            let r = sqrt(r2);
            let omega = 1.0 / (r2 * r);
            let c = source_texel(p / r);
            let rest = c.xyz - hot_excess(c.xyz, bake.values.x);
            acc = acc + vec4f(rest, 1.0) * (omega * c.w);
        }
    }
    mip0_out[o] = acc;
}

// The lobe's weights at the cosines c = n.l of four outputs: max(0, c) for the cosine,
// max(0, c) / t^2 with t = (1 + c) (a2 - 1) / 2 + 1 for GGX (D without a2 / pi).
// Mirror: bake::texels::weight
fn lobe_weights(c: vec4f) -> vec4f {
    if (bake.sizes.w == KERNEL_COSINE) {
        return max(c, vec4f(0.0));
    }
    let t = (1.0 + c) * bake.values.x + 1.0;
    return max(c, vec4f(0.0)) / (t * t);
}

// For four outputs (the columns of `normals`), [sum r w, sum g w, sum b w, sum omega w] over
// texels [start, end), one output per column of the result: each texel is loaded once for
// the four. Mirror: bake::texels::TexelSet::sums
fn sum_range(normals: mat4x3f, start: u32, end: u32) -> mat4x4f {
    var total = mat4x4f(vec4f(0.0), vec4f(0.0), vec4f(0.0), vec4f(0.0));
    var i = start;
    loop {
        if (i >= end) {
            break;
        }
        let block_end = min(i + SUM_BLOCK, end);
        var p0 = vec4f(0.0);
        var p1 = vec4f(0.0);
        var p2 = vec4f(0.0);
        var p3 = vec4f(0.0);
        for (var k = i; k < block_end; k = k + 1u) {
            let a = texels[2u * k];
            let v = vec4f(texels[2u * k + 1u].xyz, a.w);
            let w = lobe_weights(a.xyz * normals);
            p0 = p0 + v * w.x;
            p1 = p1 + v * w.y;
            p2 = p2 + v * w.z;
            p3 = p3 + v * w.w;
        }
        total = total + mat4x4f(p0, p1, p2, p3);
        i = block_end;
    }
    return total;
}

// GPU only: one texel's terms of four outputs' sums (a column per output).
fn texel_terms(normals: mat4x3f, index: u32) -> mat4x4f {
    let a = texels[2u * index];
    let v = vec4f(texels[2u * index + 1u].xyz, a.w);
    let w = lobe_weights(a.xyz * normals);
    return mat4x4f(v * w.x, v * w.y, v * w.z, v * w.w);
}

// The rest's sums over the near-far cells for four outputs of tile `tile` (tiles[2 tile]:
// centre and near cosine limit; tiles[2 tile + 1].x: the outer limit): an outer cell past its
// limit adds its own texel, else its cells; a cell nearer than the near limit adds its fine
// texels, a farther one its coarse texel. The outer cells' directions and cell ranges follow
// the cells' in cell_dirs and cell_ranges. Mirror: bake::prefilter::NearFar::set_around
fn near_far_sums(normals: mat4x3f, tile: u32) -> mat4x4f {
    let cells = bake.ranges.w;
    let fine = bake.ranges.z;
    let coarse = bake.more.x;
    let outer = bake.more.z;
    let outers = bake.more.w;
    let t = tiles[2u * tile];
    let cos_outer = tiles[2u * tile + 1u].x;
    let zero = mat4x4f(vec4f(0.0), vec4f(0.0), vec4f(0.0), vec4f(0.0));
    var total = zero;
    var far = zero;
    var far_terms = 0u;
    for (var o = 0u; o < outers; o = o + 1u) {
        if (dot(t.xyz, cell_dirs[cells + o].xyz) <= cos_outer) {
            far = far + texel_terms(normals, outer + o);
            far_terms = far_terms + 1u;
        } else {
            let span = cell_ranges[cells + o];
            for (var c = span.x; c < span.y; c = c + 1u) {
                if (dot(t.xyz, cell_dirs[c].xyz) > t.w) {
                    let r = cell_ranges[c];
                    total = total + sum_range(normals, fine + r.x, fine + r.y);
                } else {
                    far = far + texel_terms(normals, coarse + c);
                    far_terms = far_terms + 1u;
                }
            }
        }
        if (far_terms >= SUM_BLOCK) {
            total = total + far;
            far = zero;
            far_terms = 0u;
        }
    }
    return total + far;
}

// GPU only: one output's part of level_values (the rest's normalised sum plus the hot part's
// sum times its normalisation; the cosine kernel: the plain sum).
fn level_column(rest: vec4f, hot: vec4f) -> vec3f {
    if (bake.sizes.w == KERNEL_COSINE) {
        return rest.xyz;
    }
    let rest_value = select(vec3f(0.0), rest.xyz / rest.w, rest.w > 0.0);
    return rest_value + hot.xyz * bake.values.y;
}

// The level's values at four outputs (the columns of `normals`). Mirror: bake::prefilter::LevelFilter::at_with
fn level_values(normals: mat4x3f, tile: u32) -> mat4x3f {
    let rest_offset = bake.ranges.z;
    var rest: mat4x4f;
    if (bake.sizes.z == MODE_NEAR_FAR) {
        rest = near_far_sums(normals, tile);
    } else {
        rest = sum_range(normals, rest_offset, rest_offset + bake.ranges.w);
    }
    let hot = sum_range(normals, bake.ranges.x, bake.ranges.x + bake.ranges.y);
    return mat4x3f(
        level_column(rest[0], hot[0]),
        level_column(rest[1], hot[1]),
        level_column(rest[2], hot[2]),
        level_column(rest[3], hot[3]),
    );
}

// GPU only: one workgroup per 16 x 16 tile of outputs (the CPU's bake_tiled runs the same
// tiles on threads), each invocation four outputs of one column (rows r, r + 4, r + 8,
// r + 12), so each texel is loaded once for four outputs; every invocation of a tile reads the
// same texel at each step (a broadcast load).
@compute @workgroup_size(16, 4, 1)
fn bake_level_main(@builtin(workgroup_id) wg: vec3u, @builtin(local_invocation_id) lid: vec3u) {
    let face = bake.sizes.x;
    let tile_y = wg.y + bake.sizes.y;
    let x = wg.x * TILE + lid.x;
    let y0 = tile_y * TILE + lid.y;
    if (x >= 6u * face || y0 >= face) {
        return;
    }
    let tile = tile_y * bake.more.y + wg.x;
    // Rows past the face's edge repeat the last row (computed, not written).
    let last = face - 1u;
    let normals = mat4x3f(
        strip_texel_dir(x, y0, face),
        strip_texel_dir(x, min(y0 + 4u, last), face),
        strip_texel_dir(x, min(y0 + 8u, last), face),
        strip_texel_dir(x, min(y0 + 12u, last), face),
    );
    let values = level_values(normals, tile);
    for (var j = 0u; j < 4u; j = j + 1u) {
        let y = y0 + 4u * j;
        if (y < face) {
            level_out[y * 6u * face + x] = vec4f(values[j], 0.0);
        }
    }
}

// Mirror: sampling::qmc::radical_inverse_vdc
fn radical_inverse(i: u32) -> f32 {
    return f32(reverseBits(i)) * (1.0 / 4294967296.0);
}

// Mirror: sampling::qmc::hammersley
fn hammersley(i: u32, n: u32) -> vec2f {
    return vec2f((f32(i) + 0.5) / f32(n), radical_inverse(i));
}

// Mirror: brdf::ggx::schlick_weight
fn schlick_weight(cos_theta: f32) -> f32 {
    let m = clamp(1.0 - cos_theta, 0.0, 1.0);
    let m2 = m * m;
    return m2 * m2 * m;
}

// (scale, bias) at one n.v and roughness. Mirror: bake::brdf_lut::integrate
fn lut_integrate(n_dot_v: f32, roughness: f32, masking: u32, samples: u32) -> vec2f {
    let nov = clamp(n_dot_v, 1e-4, 1.0);
    let r = clamp(roughness, 0.0, 1.0);
    let alpha = r * r;
    if (alpha < MIN_ALPHA) {
        let fc = schlick_weight(nov);
        return vec2f(1.0 - fc, fc);
    }
    let v = vec3f(sqrt(max(1.0 - nov * nov, 0.0)), 0.0, nov);
    let g1_v = ggx_g1(v, alpha);
    if (g1_v <= 0.0) {
        return vec2f(0.0);
    }
    var total = vec2f(0.0);
    var part = vec2f(0.0);
    for (var i = 0u; i < samples; i = i + 1u) {
        let h = sample_ggx_vndf(v, alpha, hammersley(i, samples));
        let l = reflect_about(v, h);
        if (l.z > 0.0) {
            let weight = ggx_g2(l, v, alpha, masking) / g1_v;
            let fc = schlick_weight(max(dot(v, h), 0.0));
            part = part + vec2f(1.0 - fc, fc) * weight;
        }
        if ((i + 1u) % SUM_BLOCK == 0u) {
            total = total + part;
            part = vec2f(0.0);
        }
    }
    return (total + part) / f32(samples);
}

// GPU only: one invocation per LUT texel (the CPU runs rows on threads).
@compute @workgroup_size(8, 8, 1)
fn bake_lut_main(@builtin(global_invocation_id) gid: vec3u) {
    let size = bake.sizes.x;
    let row = gid.y + bake.sizes.w;
    if (gid.x >= size || row >= bake.ranges.x) {
        return;
    }
    let nov = (f32(gid.x) + 0.5) / f32(size);
    let roughness = (f32(row) + 0.5) / f32(size);
    let sb = lut_integrate(nov, roughness, bake.sizes.z, bake.sizes.y);
    lut_out[row * size + gid.x] = vec4f(sb, sb.x + sb.y, 0.0);
}
