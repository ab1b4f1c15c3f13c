//! KTX2 reader (header, level index, DFD framing, Zstandard levels, BC6H and packed floats): any input
//! must give a texture or an error, never a crash, and the decoded size must respect the limits.
#![no_main]
use envscope::io::{load_bytes, FileFormat, Limits};
use libfuzzer_sys::fuzz_target;

const LIMITS: Limits = Limits { max_width: 4096, max_height: 4096, max_texels: 1 << 20 };

fuzz_target!(|data: &[u8]| {
    if let Ok(loaded) = load_bytes(data, FileFormat::Ktx2, &LIMITS) {
        let img = &loaded.image;
        assert!(img.width() > 0 && img.height() > 0);
        // A cube opens as its level 0's six faces side by side.
        assert!((img.width() * img.height()) as u64 <= 6 * LIMITS.max_texels);
        assert!(loaded.texture.is_some());
    }
});
