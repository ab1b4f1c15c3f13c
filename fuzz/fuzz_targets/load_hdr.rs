//! Radiance `.hdr` decoder: any input must give an image or an error, never a panic, and the
//! decoded size must respect the limits.
#![no_main]
use envscope::io::{load_bytes, FileFormat, Limits};
use libfuzzer_sys::fuzz_target;

// Tight limits keep each execution small; the limit check itself is part of what is tested.
const LIMITS: Limits = Limits { max_width: 4096, max_height: 4096, max_texels: 1 << 20 };

fuzz_target!(|data: &[u8]| {
    if let Ok(loaded) = load_bytes(data, FileFormat::Hdr, &LIMITS) {
        let img = &loaded.image;
        assert!(img.width() > 0 && img.height() > 0);
        assert!((img.width() * img.height()) as u64 <= LIMITS.max_texels);
        assert!(img.pixels().iter().flatten().all(|c| c.is_finite() && *c >= 0.0));
    }
});
