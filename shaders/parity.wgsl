// Formula parity: evaluates one library function per invocation on fixed inputs, so that
// tests/gpu.rs can compare it with its Rust twin. `op` selects the function; `inputs` holds
// its inputs a (the first n) then b (the next n), `out` its n results (layout per op in
// src/gpu/parity.rs). One input buffer: with the scene group's six storage buffers a second
// would pass the 8 storage buffers a stage may bind by default.

struct ParityOp {
    op: vec4u,
}

@group(1) @binding(0) var<uniform> parity: ParityOp;
@group(1) @binding(1) var<storage, read> inputs: array<vec4f>;
@group(1) @binding(2) var<storage, read_write> out: array<vec4f>;

@compute @workgroup_size(64, 1, 1)
fn parity_main(@builtin(global_invocation_id) gid: vec3u) {
    let i = gid.x;
    if (i >= arrayLength(&out)) {
        return;
    }
    let a = inputs[i];
    let b = inputs[arrayLength(&out) + i];
    var r = vec4f(0.0);
    switch parity.op.x {
        case 0u: { r = vec4f(dir_to_uv(a.xyz), 0.0, 0.0); }
        case 1u: { r = vec4f(uv_to_dir(a.xy), 0.0); }
        case 2u: { r = vec4f(sample_uniform_sphere(a.xy), 0.0); }
        case 3u: { r = vec4f(sample_cosine_hemisphere(a.xy), cosine_hemisphere_pdf(sample_cosine_hemisphere(a.xy))); }
        case 4u: { r = vec4f(ggx_d(a.xyz, a.w), ggx_lambda(a.xyz, a.w), ggx_g1(a.xyz, a.w), 0.0); }
        case 5u: { r = vec4f(ggx_g2(a.xyz, b.xyz, a.w, 0u), ggx_g2(a.xyz, b.xyz, a.w, 1u), ggx_g2(a.xyz, b.xyz, a.w, 2u), 0.0); }
        case 6u: {
            let h = sample_ggx_vndf(a.xyz, a.w, b.xy);
            r = vec4f(h, ggx_vndf_pdf(a.xyz, h, a.w));
        }
        case 7u: { r = vec4f(fresnel_schlick_rgb(a.xyz, a.w), power_heuristic(b.x, b.y)); }
        case 8u: { r = vec4f(env_eval(a.xyz), 0.0); }
        case 9u: { r = light_sample(a.xy, a.zw, b.xy); }
        case 10u: { r = vec4f(light_pdf(a.xyz), 0.0, 0.0, 0.0); }
        case 11u: {
            let t = sphere_t(vec3f(0.0, 0.6, 0.0), 0.6, a.xyz, normalize(b.xyz), 3.4e38);
            r = vec4f(t, 0.0, 0.0, 0.0);
        }
        case 12u: { r = vec4f(camera_dir(a.x, a.y), 0.0); }
        case 13u: { r = vec4f(frame_t(normalize(a.xyz)), frame_b(normalize(a.xyz)).x); }
        case 14u: { r = vec4f(sun_sample(u32(a.w), a.xy), params.suns[u32(a.w)].radiance_pdf.w); }
        case 15u: { r = vec4f(suns_eval(a.xyz), 0.0); }
        case 16u: { r = vec4f(suns_eval_mis(a.xyz, b.x), 0.0); }
        default: {}
    }
    out[i] = r;
}
