//! Formula parity: run one WGSL library function over fixed inputs on the GPU
//! (`shaders/parity.wgsl`), for comparison with its Rust twin.
//!
//! Ops (inputs `a`, `b`, output `r`, all `vec4`): 0 `dir_to_uv(a.xyz)`, 1 `uv_to_dir(a.xy)`,
//! 2 `sample_uniform_sphere(a.xy)`, 3 `sample_cosine_hemisphere(a.xy)` (+ pdf in w),
//! 4 `(ggx_d, ggx_lambda, ggx_g1)(a.xyz, alpha = a.w)`, 5 `g2` of the three maskings for
//! `(l = a.xyz, v = b.xyz, alpha = a.w)`, 6 `sample_ggx_vndf(v = a.xyz, alpha = a.w, u = b.xy)`
//! (+ its pdf), 7 `fresnel_schlick_rgb(f0 = a.xyz, cos = a.w)` and `power_heuristic(b.x, b.y)`,
//! 8 `env_eval(a.xyz)`, 9 `light_sample(a.xy, a.zw, b.xy)`, 10 `light_pdf(a.xyz)`,
//! 11 `sphere_t` of the sphere (0, 0.6, 0) r 0.6 from `a.xyz` along `b.xyz`, 12
//! `camera_dir(a.x, a.y)`, 13 `frame_t(a.xyz)` and `frame_b(a.xyz).x`, 14 `sun_sample(k = a.w,
//! a.xy)` (direction, the sun's pdf), 15 `suns_eval(a.xyz)`, 16 `suns_eval_mis(a.xyz, b.x)`.

use super::tracer::GpuTracer;
use wgpu::util::DeviceExt;

impl GpuTracer {
    /// Evaluate parity op `op` on `a[i], b[i]` with this tracer's scene bound.
    pub fn run_parity(&self, op: u32, a: &[[f32; 4]], b: &[[f32; 4]]) -> Vec<[f32; 4]> {
        assert_eq!(a.len(), b.len());
        let ctx = self.context();
        let device = &ctx.device;
        let n = a.len().max(1);
        let opb = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("parity op"),
            contents: bytemuck::cast_slice(&[op, 0, 0, 0]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        // a then b, each padded with zeros to n entries (one buffer: see shaders/parity.wgsl).
        let mut inputs = vec![[0.0f32; 4]; 2 * n];
        inputs[..a.len()].copy_from_slice(a);
        inputs[n..n + b.len().min(n)].copy_from_slice(&b[..b.len().min(n)]);
        let ib = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("parity inputs"),
            contents: bytemuck::cast_slice(&inputs),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let size = (n * 16) as u64;
        let out = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("parity out"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let read = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("parity read"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty,
            count: None,
        };
        let buf = |ty| wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("parity"),
            entries: &[
                entry(0, buf(wgpu::BufferBindingType::Uniform)),
                entry(1, buf(wgpu::BufferBindingType::Storage { read_only: true })),
                entry(2, buf(wgpu::BufferBindingType::Storage { read_only: false })),
            ],
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("parity"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: opb.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: ib.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: out.as_entire_binding() },
            ],
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("parity"),
            source: wgpu::ShaderSource::Wgsl(super::module_source(super::PARITY_WGSL).into()),
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("parity"),
            bind_group_layouts: &[Some(&self.scene_layout), Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("parity"),
            layout: Some(&pl),
            module: &module,
            entry_point: Some("parity_main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, self.scene_group(), &[]);
            pass.set_bind_group(1, &group, &[]);
            pass.dispatch_workgroups((n as u32).div_ceil(64), 1, 1);
        }
        encoder.copy_buffer_to_buffer(&out, 0, &read, 0, size);
        ctx.queue.submit([encoder.finish()]);
        let bytes = ctx.read_buffer(&read);
        bytemuck::cast_slice::<u8, [f32; 4]>(&bytes)[..a.len()].to_vec()
    }
}
