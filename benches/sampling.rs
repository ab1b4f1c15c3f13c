//! Criterion benchmarks of environment-distribution building and sampling (CDF vs alias) on
//! the embedded HDRI at 1024 x 512 and resampled to 4096 x 2048, and of the batch pdf at the
//! directions the sampler drew, at 1024 x 512 and 8192 x 4096 (4 M lanes, as Mitsuba's
//! envmap benchmark takes them; at 8K a batch that size reads the CDF, its tables far beyond
//! the caches).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use envscope::mapping::{resample, Layout};
use envscope::sampling::{self, Backend, EnvSampler, Strategy};

fn benches(c: &mut Criterion) {
    let base = envscope::io::load_default().image.sanitized().0;
    let big = resample::resample(&base, Layout::Equirect, Layout::Equirect, 4096, 2048, Some(1)).unwrap();
    for (label, img) in [("1024x512", &base), ("4096x2048", &big)] {
        let mut g = c.benchmark_group(format!("env_build_{label}"));
        g.sample_size(10);
        for backend in [Backend::Cdf, Backend::Alias] {
            g.bench_function(BenchmarkId::from_parameter(format!("{backend:?}")), |b| {
                b.iter(|| EnvSampler::build(img, Layout::Equirect, Strategy::Env, backend))
            });
        }
        g.finish();

        let n = 1 << 20;
        let mut g = c.benchmark_group(format!("env_sample_{label}"));
        g.sample_size(10);
        g.throughput(Throughput::Elements(n as u64));
        for backend in [Backend::Cdf, Backend::Alias] {
            let s = EnvSampler::build(img, Layout::Equirect, Strategy::Env, backend);
            g.bench_function(BenchmarkId::from_parameter(format!("{backend:?}")), |b| {
                b.iter(|| sampling::draw(&s, n, 1))
            });
        }
        let s = EnvSampler::build(img, Layout::Equirect, Strategy::Env, Backend::Cdf);
        let dirs: Vec<_> =
            sampling::draw(&EnvSampler::build(img, Layout::Equirect, Strategy::Uniform, Backend::Cdf), n, 2)
                .into_iter()
                .map(|x| x.direction)
                .collect();
        g.bench_function("pdf", |b| b.iter(|| dirs.iter().map(|&d| s.pdf(d) as f64).sum::<f64>()));
        g.finish();
    }
    let huge = resample::resample(&base, Layout::Equirect, Layout::Equirect, 8192, 4096, Some(1)).unwrap();
    let lanes = 4_000_000;
    for (label, img) in [("1024x512", &base), ("8192x4096", &huge)] {
        let s = EnvSampler::build(img, Layout::Equirect, Strategy::Env, Backend::Cdf);
        let u: Vec<[f64; 2]> = {
            let mut rng = sampling::rng_for(5, 0);
            (0..lanes).map(|_| sampling::next_2d(&mut rng)).collect()
        };
        let (u0, u1): (Vec<f64>, Vec<f64>) = u.iter().map(|p| (p[0], p[1])).unzip();
        let mut drawn = sampling::batch::DirectionBatch::zeroed(lanes);
        s.sample_batch(&u0, &u1, &mut drawn);
        let mut pdf = vec![0.0f32; lanes];
        let mut g = c.benchmark_group(format!("batch_pdf_{label}"));
        g.sample_size(10);
        g.throughput(Throughput::Elements(lanes as u64));
        g.bench_function("drawn", |b| b.iter(|| s.pdf_batch(&drawn.x, &drawn.y, &drawn.z, &mut pdf)));
        g.finish();
    }
}

criterion_group!(sampling_benches, benches);
criterion_main!(sampling_benches);
