// Path-tracing pass: adds view.frame.z samples per pixel to the accumulation (rgb = sum of
// radiance, a = sample count), ping-ponging between two rgba32float textures.
// Mirror: trace::render::Tracer::radiance (src/trace/render.rs).

@group(1) @binding(0) var accum_in: texture_2d<f32>;
@group(1) @binding(1) var accum_out: texture_storage_2d<rgba32float, write>;

// Where the previous segment came from (trace::render's `Prev`).
const PREV_CAMERA: u32 = 0u;
const PREV_DELTA: u32 = 1u;
const PREV_SAMPLED: u32 = 2u;

// GPU only: the CPU tests the accumulated value with `Vec3::is_finite`.
fn finite3(v: vec3f) -> bool {
    return all(v == v) && all(abs(v) < vec3f(3.4e38));
}

// The weight of trace::render::Tracer::bsdf_hit (which also returns the radiance, from the
// same lookup). Mirror: trace::render::Tracer::bsdf_hit
fn bsdf_hit_weight(strategy: u32, pdf_bsdf: f32, dir: vec3f) -> f32 {
    let can_sample = params.frame.w != LIGHT_NONE;
    if (strategy == STRATEGY_BSDF || !can_sample) {
        return 1.0;
    }
    if (strategy == STRATEGY_ENV || strategy == STRATEGY_UNIFORM) {
        return 0.0;
    }
    return power_heuristic(pdf_bsdf, light_pdf(env_to_local(dir)));
}

// Mirror: trace::render::Tracer::sun_hit
fn sun_hit(strategy: u32, pdf_bsdf: f32, dir: vec3f) -> vec3f {
    if (strategy == STRATEGY_BSDF) {
        return suns_eval(dir);
    }
    if (strategy == STRATEGY_ENV || strategy == STRATEGY_UNIFORM) {
        return vec3f(0.0);
    }
    return suns_eval_mis(dir, pdf_bsdf);
}

// A kept RIS candidate (weight 0: none). Mirror: trace::render::RisSample
struct RisSample {
    dir: vec3f,
    f_radiance: vec3f,
    weight: f32,
    pdf_source: f32,
}

// RIS_CANDIDATES env draws, one kept by reservoir sampling on goal / pdf (goal, the RIS
// target: the luminance of the unshadowed f cos L), with its contribution weight
// sum / (M goal).
// Mirror: trace::render::Tracer::ris_light_sample
fn ris_light_sample(m: Material, wo: vec3f, n: vec3f, t: vec3f, b: vec3f, rng: ptr<function, Rng>) -> RisSample {
    var kept = RisSample(vec3f(0.0, 1.0, 0.0), vec3f(0.0), 0.0, 0.0);
    var weight_sum = 0.0;
    var kept_goal = 0.0;
    for (var k = 0u; k < RIS_CANDIDATES; k = k + 1u) {
        let u0 = vec2f(rng_next(rng), rng_next(rng));
        let u1 = vec2f(rng_next(rng), rng_next(rng));
        let u2 = vec2f(rng_next(rng), rng_next(rng));
        let coin = rng_next(rng);
        let ls = light_sample(u0, u1, u2);
        if (!(ls.w > 0.0)) {
            continue;
        }
        let dir = env_to_world(ls.xyz);
        if (dot(dir, n) <= 0.0) {
            continue;
        }
        let wi = vec3f(dot(dir, t), dot(dir, b), dot(dir, n));
        let fl = bsdf_eval(m, wo, wi) * env_eval(dir);
        let goal = dot(fl, vec3f(0.2126, 0.7152, 0.0722));
        if (!(goal > 0.0)) {
            continue;
        }
        let w = goal / ls.w;
        weight_sum = weight_sum + w;
        if (coin * weight_sum < w) {
            kept = RisSample(dir, fl, 0.0, ls.w);
            kept_goal = goal;
        }
    }
    if (kept_goal > 0.0) {
        kept.weight = weight_sum / (f32(RIS_CANDIDATES) * kept_goal);
        if (!(kept.weight < 3.4e38)) {
            kept.weight = 0.0;
        }
    }
    return kept;
}

// Mirror: trace::render::Tracer::radiance
fn radiance(o_in: vec3f, d_in: vec3f, rng: ptr<function, Rng>) -> vec3f {
    var sum = vec3f(0.0);
    var throughput = vec3f(1.0);
    var prev = PREV_CAMERA;
    var prev_pdf = 0.0;
    var o = o_in;
    var d = d_in;
    let strategy = params.counts.w;
    let sample_light = params.frame.w != LIGHT_NONE && strategy != STRATEGY_BSDF;
    let mis = strategy == STRATEGY_MIS || strategy == STRATEGY_MIS_COMPENSATED || strategy == STRATEGY_RIS;
    let has_suns = params.sun_info.x > 0u;
    let sample_suns = has_suns && strategy != STRATEGY_BSDF;
    let max_depth = params.counts.z;
    for (var segment = 1u; segment <= max_depth; segment = segment + 1u) {
        let hit = intersect(o, d);
        if (!hit.found) {
            var w = 1.0;
            if (prev == PREV_CAMERA) {
                w = select(1.0, 0.0, params.env.w > 0.5);
            } else if (prev == PREV_SAMPLED) {
                w = bsdf_hit_weight(strategy, prev_pdf, d);
            }
            if (w > 0.0) {
                sum = sum + throughput * env_eval(d) * w;
            }
            if (has_suns) {
                var sun = vec3f(0.0);
                if (prev == PREV_SAMPLED) {
                    sun = sun_hit(strategy, prev_pdf, d);
                } else if (prev == PREV_DELTA || params.env.w <= 0.5) {
                    sun = suns_eval(d);
                }
                sum = sum + throughput * sun;
            }
            break;
        }
        if (segment == max_depth) {
            break;
        }
        let n = hit.normal;
        let wo_world = -d;
        if (dot(wo_world, n) <= 0.0) {
            break;
        }
        let t = frame_t(n);
        let b = frame_b(n);
        let wo = vec3f(dot(wo_world, t), dot(wo_world, b), dot(wo_world, n));
        let m = materials[hit.material];
        let delta = m.kind.x == MATERIAL_MIRROR;
        if (sample_light && !delta && strategy == STRATEGY_RIS) {
            let r = ris_light_sample(m, wo, n, t, b, rng);
            if (r.weight > 0.0 && !occluded(offset_origin(hit.point, n, r.dir), r.dir)) {
                let wi = vec3f(dot(r.dir, t), dot(r.dir, b), dot(r.dir, n));
                let w = power_heuristic(r.pdf_source, bsdf_pdf(m, wo, wi));
                let c = throughput * r.f_radiance * (r.weight * w);
                if (finite3(c)) {
                    sum = sum + c;
                }
            }
        } else if (sample_light && !delta) {
            let u0 = vec2f(rng_next(rng), rng_next(rng));
            let u1 = vec2f(rng_next(rng), rng_next(rng));
            let u2 = vec2f(rng_next(rng), rng_next(rng));
            let ls = light_sample(u0, u1, u2);
            if (ls.w > 0.0) {
                let dir = env_to_world(ls.xyz);
                if (dot(dir, n) > 0.0) {
                    let li = env_eval(dir);
                    let wi = vec3f(dot(dir, t), dot(dir, b), dot(dir, n));
                    let f = bsdf_eval(m, wo, wi);
                    if (any(f != vec3f(0.0)) && any(li != vec3f(0.0)) && !occluded(offset_origin(hit.point, n, dir), dir)) {
                        var w = 1.0;
                        if (mis) {
                            w = power_heuristic(ls.w, bsdf_pdf(m, wo, wi));
                        }
                        let c = throughput * f * li * (w / ls.w);
                        if (finite3(c)) {
                            sum = sum + c;
                        }
                    }
                }
            }
        }
        if (sample_suns && !delta) {
            for (var k = 0u; k < params.sun_info.x; k = k + 1u) {
                let dir = sun_sample(k, vec2f(rng_next(rng), rng_next(rng)));
                if (dot(dir, n) <= 0.0) {
                    continue;
                }
                let wi = vec3f(dot(dir, t), dot(dir, b), dot(dir, n));
                let f = bsdf_eval(m, wo, wi);
                if (any(f != vec3f(0.0)) && !occluded(offset_origin(hit.point, n, dir), dir)) {
                    let pdf = params.suns[k].radiance_pdf.w;
                    var w = 1.0;
                    if (mis) {
                        w = power_heuristic(pdf, bsdf_pdf(m, wo, wi));
                    }
                    let c = throughput * f * params.suns[k].radiance_pdf.xyz * (w / pdf);
                    if (finite3(c)) {
                        sum = sum + c;
                    }
                }
            }
        }
        let bs = bsdf_sample(m, wo, vec2f(rng_next(rng), rng_next(rng)));
        if (!bs.valid) {
            break;
        }
        throughput = throughput * bs.weight;
        if (all(throughput == vec3f(0.0))) {
            break;
        }
        let nd = normalize(t * bs.wi.x + b * bs.wi.y + n * bs.wi.z);
        prev = select(PREV_SAMPLED, PREV_DELTA, bs.delta);
        prev_pdf = bs.pdf;
        o = offset_origin(hit.point, n, nd);
        d = nd;
    }
    return sum;
}

@compute @workgroup_size(8, 8, 1)
fn trace_main(@builtin(global_invocation_id) gid: vec3u) {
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
    var count = 0.0;
    for (var k = 0u; k < view.frame.z; k = k + 1u) {
        var rng = rng_new(pixel, view.frame.y + k, view.frame.x);
        let px = f32(gid.x) + rng_next(&rng);
        let py = f32(gid.y) + rng_next(&rng);
        let l = radiance(view.origin_half_x.xyz, camera_dir(px, py), &rng);
        if (finite3(l)) {
            added = added + l;
        }
        count = count + 1.0;
    }
    textureStore(accum_out, vec2u(gid.x, gid.y), vec4f(acc.xyz + added, acc.w + count));
}
