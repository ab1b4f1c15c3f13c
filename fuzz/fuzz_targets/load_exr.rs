//! OpenEXR decoder (the `exr` crate behind envscope's limits and layer selection): any input
//! must give an image or an error, never a crash, and the decoded size must respect the limits.
#![no_main]
use envscope::io::{load_bytes, FileFormat, Limits};
use libfuzzer_sys::fuzz_target;

const LIMITS: Limits = Limits { max_width: 4096, max_height: 4096, max_texels: 1 << 20 };

fuzz_target!(|data: &[u8]| {
    if let Ok(loaded) = load_bytes(data, FileFormat::Exr, &LIMITS) {
        let img = &loaded.image;
        assert!(img.width() > 0 && img.height() > 0);
        assert!((img.width() * img.height()) as u64 <= LIMITS.max_texels);
    }
});
