//! Batch draws and pdfs (`sampling::batch`) against the scalar calls, bit for bit: every
//! strategy, layout and backend, on smooth maps and the stiff suite (a one-texel sun 1e9 times
//! the sky, black, NaN/Inf/negative texels, 1x1 and 3x2 maps), at directions on texel edges,
//! the poles and the seam as well as random ones; lane counts that are not multiples of a block.

mod support;

use envscope::mapping::Layout;
use envscope::sampling::batch::{DirectionBatch, BLOCK, PARALLEL_CHUNK};
use envscope::sampling::{Backend, EnvSampler, Strategy};
use envscope::HdrImage;
use glam::Vec3;
use rand::{Rng, SeedableRng};

fn maps() -> Vec<(String, Layout, HdrImage)> {
    let mut stiff = vec![
        ("gradient 64x32".to_string(), support::gradient(64, 32)),
        ("noise 37x23".into(), support::noise(37, 23, 3, 5.0)),
        ("sun 1e9 on 128x64".into(), support::hot_texel(128, 64, 77, 20, 1.0, 1e9)),
        ("black 16x8".into(), support::constant(16, 8, 0.0)),
        ("constant 16x8".into(), support::constant(16, 8, 2.0)),
        ("1x1".into(), support::constant(1, 1, 3.0)),
        ("3x2".into(), support::noise(3, 2, 5, 1.0)),
    ];
    let mut bad = support::noise(32, 16, 9, 2.0);
    bad.set(3, 3, [f32::NAN, 1.0, 1.0]);
    bad.set(4, 3, [f32::INFINITY, 1.0, 1.0]);
    bad.set(5, 3, [-2.0, -1e-4, 1.0]);
    stiff.push(("NaN/Inf/negative 32x16".into(), bad));
    let mut out: Vec<(String, Layout, HdrImage)> =
        stiff.into_iter().map(|(name, img)| (name, Layout::Equirect, img)).collect();
    let src = support::gradient(64, 32);
    for layout in [Layout::EqualArea, Layout::Octahedral, Layout::CubeCross] {
        let (w, h) = layout.dims_for_size(if layout.is_cube() { 8 } else { 16 });
        let img = envscope::mapping::resample::resample(&src, Layout::Equirect, layout, w, h, None).unwrap();
        out.push((format!("gradient as {layout}"), layout, img));
    }
    out
}

/// Random directions, plus ones on every texel edge (row and column boundaries), the poles
/// and the seam, for a `w x h` equirect grid.
fn directions(w: usize, h: usize, n: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut dirs: Vec<Vec3> = (0..n)
        .map(|_| {
            let z: f32 = rng.random_range(-1.0..1.0);
            let phi: f32 = rng.random_range(0.0..std::f32::consts::TAU);
            let r = (1.0 - z * z).max(0.0).sqrt();
            Vec3::new(r * phi.cos(), z, r * phi.sin())
        })
        .collect();
    for y in 0..=h {
        for x in 0..=w.min(64) {
            let u = x as f64 / w as f64;
            let v = y as f64 / h as f64;
            dirs.push(envscope::mapping::equirect::uv_to_dir_f64(u, v).as_vec3());
            // Just either side of the edge.
            dirs.push(envscope::mapping::equirect::uv_to_dir_f64(u + 1e-9, v - 1e-9).as_vec3());
        }
    }
    dirs.extend([
        Vec3::Y,
        -Vec3::Y,
        -Vec3::X,
        Vec3::new(-1.0, 0.0, -1e-9).normalize(),
        Vec3::new(-1.0, 0.0, 1e-9).normalize(),
    ]);
    dirs
}

#[test]
fn batch_pdf_equals_the_scalar_pdf_bit_for_bit() {
    for (name, layout, img) in maps() {
        for strategy in Strategy::ALL {
            for backend in [Backend::Cdf, Backend::Alias] {
                let s = EnvSampler::build(&img, layout, strategy, backend);
                let dirs = directions(img.width(), img.height(), 3 * BLOCK + 5, 11);
                let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (
                    dirs.iter().map(|d| d.x).collect(),
                    dirs.iter().map(|d| d.y).collect(),
                    dirs.iter().map(|d| d.z).collect(),
                );
                let mut out = vec![f32::NAN; dirs.len()];
                s.pdf_batch(&x, &y, &z, &mut out);
                for (i, d) in dirs.iter().enumerate() {
                    let scalar = s.pdf(*d);
                    assert_eq!(
                        out[i].to_bits(),
                        scalar.to_bits(),
                        "{name} {strategy} {backend:?}: lane {i} at {d}: batch {} vs scalar {scalar}",
                        out[i]
                    );
                }
            }
        }
    }
}

#[test]
fn batch_draws_equal_the_scalar_draws_bit_for_bit() {
    for (name, layout, img) in maps() {
        for strategy in Strategy::ALL {
            for backend in [Backend::Cdf, Backend::Alias] {
                let s = EnvSampler::build(&img, layout, strategy, backend);
                let n = 2 * BLOCK + 7;
                let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
                let mut u0: Vec<f64> = (0..n).map(|_| rng.random()).collect();
                let mut u1: Vec<f64> = (0..n).map(|_| rng.random()).collect();
                // The ends of [0, 1).
                u0.extend([0.0, 0.999_999_999_999, 0.5]);
                u1.extend([0.999_999_999_999, 0.0, 0.5]);
                let mut out = DirectionBatch::default();
                s.sample_batch(&u0, &u1, &mut out);
                assert_eq!(out.len(), u0.len());
                for i in 0..u0.len() {
                    let scalar = s.sample([u0[i], u1[i]]);
                    let batch = out.direction(i);
                    assert_eq!(
                        (batch.to_array().map(f32::to_bits), out.pdf[i].to_bits()),
                        (scalar.direction.to_array().map(f32::to_bits), scalar.pdf.to_bits()),
                        "{name} {strategy} {backend:?}: lane {i}: batch {batch} {} vs scalar {:?}",
                        out.pdf[i],
                        scalar
                    );
                }
            }
        }
    }
}

#[test]
fn batches_larger_than_a_thread_chunk_are_split_and_joined_in_order() {
    let img = support::hot_texel(256, 128, 10, 40, 0.5, 1e6);
    let s = EnvSampler::build(&img, Layout::Equirect, Strategy::Env, Backend::Cdf);
    let n = 2 * PARALLEL_CHUNK + 3;
    let u0: Vec<f64> = (0..n).map(|i| (i as f64 * 0.618_033_988_75).fract()).collect();
    let u1: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) / n as f64).collect();
    let mut out = DirectionBatch::default();
    s.sample_batch(&u0, &u1, &mut out);
    let mut pdf = vec![0.0; n];
    s.pdf_batch(&out.x, &out.y, &out.z, &mut pdf);
    for i in (0..n).step_by(997).chain([n - 1]) {
        let scalar = s.sample([u0[i], u1[i]]);
        assert_eq!((out.direction(i), out.pdf[i]), (scalar.direction, scalar.pdf), "lane {i}");
        assert!(
            (pdf[i] - out.pdf[i]).abs() <= 1e-4 * out.pdf[i],
            "lane {i}: pdf {} of a draw of {}",
            pdf[i],
            out.pdf[i]
        );
    }
}

#[test]
fn batch_eval_equals_the_scalar_eval_bit_for_bit() {
    use envscope::trace::env::{EnvFilter, EnvLight};
    for (name, img) in [
        ("sun 1e9", support::hot_texel(128, 64, 77, 20, 1.0, 1e9)),
        ("noise 37x23", support::noise(37, 23, 3, 5.0)),
        ("1x1", support::constant(1, 1, 3.0)),
        ("black", support::constant(8, 4, 0.0)),
    ] {
        for filter in [EnvFilter::Bilinear, EnvFilter::Nearest] {
            let light = EnvLight::new(&img, 1.5, 33.0, filter, None);
            let dirs = directions(img.width(), img.height(), 2 * BLOCK + 9, 3);
            let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (
                dirs.iter().map(|d| d.x).collect(),
                dirs.iter().map(|d| d.y).collect(),
                dirs.iter().map(|d| d.z).collect(),
            );
            let mut out = vec![[f32::NAN; 3]; dirs.len()];
            light.eval_batch(&x, &y, &z, &mut out);
            for (i, d) in dirs.iter().enumerate() {
                let scalar = light.eval(*d).to_array();
                assert_eq!(out[i].map(f32::to_bits), scalar.map(f32::to_bits), "{name} {filter}: lane {i} at {d}");
            }
        }
    }
}

#[test]
fn batch_pdfs_read_the_block_cdf_weights_as_the_scalar_pdf_does() {
    // A small batch reads a texel's f32 weight and its row's factor; one of a quarter of the
    // texels or more builds the small map's f32 density table first. Rows that sum to zero hold
    // ones in the weights (a uniform conditional) and must still read as density 0.
    let mut black_rows = support::noise(300, 150, 9, 4.0);
    for y in 0..40 {
        for x in 0..300 {
            black_rows.set(x, y, [0.0, 0.0, 0.0]);
        }
    }
    for (name, img) in [
        ("sun 1e9 on 512x256", support::hot_texel(512, 256, 300, 3, 1.0, 1e9)),
        ("noise 200x100", support::noise(200, 100, 7, 3.0)),
        ("black top rows 300x150", black_rows),
    ] {
        let s = EnvSampler::build(&img, Layout::Equirect, Strategy::Env, Backend::Cdf);
        let texels = img.width() * img.height();
        // A small batch (random directions and some edges) and one of a direction a texel.
        for (random, keep, seed) in [(500, 900, 21), (texels, usize::MAX, 22)] {
            let mut dirs = directions(img.width(), img.height(), random, seed);
            dirs.truncate(keep);
            let mut pdf = vec![f32::NAN; dirs.len()];
            s.pdf_directions(&dirs, &mut pdf);
            for (d, p) in dirs.iter().zip(&pdf) {
                assert_eq!(p.to_bits(), s.pdf(*d).to_bits(), "{name}: at {d}");
                if name.starts_with("black") && d.y > (std::f32::consts::PI * 39.0 / 150.0).cos() {
                    assert_eq!(*p, 0.0, "{name}: a black row reads density 0 at {d}");
                }
            }
        }
    }
}

#[test]
fn grid_pdfs_and_draws_through_the_batch_equal_the_scalar_calls() {
    for (name, layout, img) in maps() {
        let s = EnvSampler::build(&img, layout, Strategy::Env, Backend::Cdf);
        let (w, h) = (33, 17);
        let grid = s.pdf_equirect_grid(w, h);
        for y in 0..h {
            for x in 0..w {
                let d = envscope::mapping::equirect::uv_to_dir(glam::Vec2::new(
                    (x as f32 + 0.5) / w as f32,
                    (y as f32 + 0.5) / h as f32,
                ));
                assert_eq!(grid[y * w + x].to_bits(), s.pdf(d).to_bits(), "{name}: grid texel ({x}, {y})");
            }
        }
        let n = 3 * BLOCK + 1;
        let drawn = envscope::sampling::draw(&s, n, 77);
        let mut rng = envscope::sampling::rng_for(77, 0);
        for (i, smp) in drawn.iter().enumerate() {
            let scalar = s.sample(envscope::sampling::next_2d(&mut rng));
            assert_eq!((smp.direction, smp.pdf), (scalar.direction, scalar.pdf), "{name}: draw {i}");
        }
    }
}

/// Tables beyond the caches (more than 8 MB) take the prefetching pipeline, in steps of a few
/// lanes over thread chunks: still the scalar pdf bit for bit, through the block CDF's weights
/// (40 000 lanes), the density table (a quarter of the texels) and the alias table, at random
/// directions, texel edges, the poles and the seam.
#[test]
fn pdfs_over_tables_beyond_the_caches_equal_the_scalar_pdf_bit_for_bit() {
    // 2304 x 1152: the weights and the density table are 10.6 MB each, the alias table larger.
    let (w, h) = (2304, 1152);
    let mut img = support::noise(w, h, 13, 2.0);
    img.set(1000, 300, [1e9, 1e9, 1e9]);
    for backend in [Backend::Cdf, Backend::Alias] {
        let s = EnvSampler::build(&img, Layout::Equirect, Strategy::Env, backend);
        // Random directions, with the edges of the first 64 columns of every row.
        for (lanes, seed) in [(40_000, 31), (w * h / 4, 32)] {
            let dirs = directions(w, h, lanes, seed);
            assert!(dirs.len() > 2 * PARALLEL_CHUNK);
            let mut pdf = vec![f32::NAN; dirs.len()];
            s.pdf_directions(&dirs, &mut pdf);
            for (i, (d, p)) in dirs.iter().zip(&pdf).enumerate().step_by(3) {
                assert_eq!(p.to_bits(), s.pdf(*d).to_bits(), "{backend:?}: lane {i} at {d}");
            }
        }
    }
}
