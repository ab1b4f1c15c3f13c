//! Low-discrepancy point sets for deterministic quadrature (the bake's lobe integrals and the
//! BRDF LUT): the base-2 van der Corput radical inverse and the Hammersley set built on it.

/// Van der Corput radical inverse in base 2.
/// Mirror: `fn radical_inverse` in shaders/bake.wgsl.
#[inline]
pub fn radical_inverse_vdc(mut bits: u32) -> f32 {
    bits = bits.rotate_right(16);
    bits = ((bits & 0x5555_5555) << 1) | ((bits & 0xAAAA_AAAA) >> 1);
    bits = ((bits & 0x3333_3333) << 2) | ((bits & 0xCCCC_CCCC) >> 2);
    bits = ((bits & 0x0F0F_0F0F) << 4) | ((bits & 0xF0F0_F0F0) >> 4);
    bits = ((bits & 0x00FF_00FF) << 8) | ((bits & 0xFF00_FF00) >> 8);
    bits as f32 * (1.0 / 4_294_967_296.0)
}

/// Point `i` of an `n`-point Hammersley set in `[0,1)^2`.
/// Mirror: `fn hammersley` in shaders/bake.wgsl.
#[inline]
pub fn hammersley(i: u32, n: u32) -> [f32; 2] {
    [(i as f32 + 0.5) / n as f32, radical_inverse_vdc(i)]
}
