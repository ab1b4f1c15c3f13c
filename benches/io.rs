//! Criterion benchmarks of loading, statistics and layout conversion on the embedded HDRI.

use criterion::{criterion_group, criterion_main, Criterion};
use envscope::io::{self, FileFormat, Limits, SaveOptions};
use envscope::mapping::{resample, Layout};

fn benches(c: &mut Criterion) {
    let limits = Limits::default();
    let img = io::load_default().image.sanitized().0;
    let zip_exr = io::save_bytes(&img, FileFormat::Exr, &SaveOptions::default()).unwrap();
    let hdr = io::save_bytes(&img, FileFormat::Hdr, &SaveOptions::default()).unwrap();

    let mut g = c.benchmark_group("load_1024x512");
    g.sample_size(10);
    g.bench_function("exr_dwab_embedded", |b| {
        b.iter(|| io::load_bytes(io::DEFAULT_HDRI, FileFormat::Exr, &limits).unwrap())
    });
    g.bench_function("exr_zip_half", |b| b.iter(|| io::load_bytes(&zip_exr, FileFormat::Exr, &limits).unwrap()));
    g.bench_function("hdr_rle", |b| b.iter(|| io::load_bytes(&hdr, FileFormat::Hdr, &limits).unwrap()));
    g.finish();

    let mut g = c.benchmark_group("analyse_1024x512");
    g.sample_size(10);
    g.bench_function("statistics", |b| b.iter(|| envscope::stats::Statistics::of(&img, Layout::Equirect)));
    g.bench_function("to_cube_256", |b| {
        b.iter(|| resample::resample(&img, Layout::Equirect, Layout::CubeCross, 1024, 768, None).unwrap())
    });
    g.finish();
}

criterion_group!(io_benches, benches);
criterion_main!(io_benches);
