//! Large buffers backed by transparent huge pages where the OS allows it.
//!
//! An 8192 x 4096 map's sampling tables are ~400 MB; first-touching them with 4 KiB pages costs
//! about 100 000 page faults, a large share of the build time. On Linux with THP in `madvise`
//! mode (the common default) the buffers are marked `MADV_HUGEPAGE` before first touch, so they
//! fault in 2 MiB at a time. Elsewhere this is a plain `Vec`.

/// Buffers smaller than this are left alone (huge pages would not pay off).
const HUGE_THRESHOLD_BYTES: usize = 8 << 20;

/// A `Vec<T>` of `n` copies of `value`, its memory advised for huge pages before it is
/// written, and written in parallel so that first-touch faults spread over the cores.
pub fn filled_vec<T: Copy + Send + Sync>(n: usize, value: T) -> Vec<T> {
    use rayon::prelude::*;
    let mut v: Vec<T> = Vec::with_capacity(n);
    advise_huge(v.as_ptr() as usize, n * std::mem::size_of::<T>());
    v.spare_capacity_mut()[..n].par_chunks_mut(1 << 16).for_each(|chunk| {
        for slot in chunk {
            slot.write(value);
        }
    });
    // SAFETY: the parallel loop above wrote all `n` slots of the reserved capacity.
    unsafe { v.set_len(n) };
    v
}

/// A `Vec<T>` of `n` zeros (a type whose all-zero bytes are its zero), its memory advised for
/// huge pages. The zeros come from the allocator's fresh pages (`calloc`), so nothing writes
/// them: for a buffer that is about to be filled, this saves a whole pass over memory.
pub fn zeroed_vec<T: bytemuck::Zeroable + Clone>(n: usize) -> Vec<T> {
    let v = vec![T::zeroed(); n];
    advise_huge(v.as_ptr() as usize, n * std::mem::size_of::<T>());
    v
}

#[cfg(target_os = "linux")]
fn advise_huge(start: usize, bytes: usize) {
    if bytes < HUGE_THRESHOLD_BYTES {
        return;
    }
    let page = 4096usize;
    let aligned = start.div_ceil(page) * page;
    let end = start + bytes;
    if end <= aligned {
        return;
    }
    // SAFETY: the range lies inside a live allocation of at least `bytes` bytes (the Vec's
    // capacity), starts on a page boundary, and MADV_HUGEPAGE only changes how the kernel backs
    // the pages, never their contents. A failure (e.g. THP disabled) is harmless and ignored.
    unsafe {
        libc::madvise(aligned as *mut libc::c_void, end - aligned, libc::MADV_HUGEPAGE);
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge(_start: usize, _bytes: usize) {}

/// The machine's memory, in bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Memory {
    pub total: u64,
    /// What the kernel estimates can be allocated without swapping.
    pub available: u64,
}

/// This process's peak resident memory in bytes (Linux: `VmHWM` of `/proc/self/status`; None
/// elsewhere).
pub fn peak_resident_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// The machine's memory (Linux: `/proc/meminfo`; None elsewhere or when it cannot be read).
pub fn memory() -> Option<Memory> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let field = |name: &str| -> Option<u64> {
        let line = text.lines().find(|l| l.starts_with(name))?;
        let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib * 1024)
    };
    Some(Memory { total: field("MemTotal:")?, available: field("MemAvailable:")? })
}

/// Refuse work that needs more memory than the machine has available, before allocating
/// any of it. `what` says what the memory is for ("--n 10^12 samples").
pub fn check_budget(what: impl Into<String>, bytes: u64) -> Result<(), crate::error::ErrorKind> {
    let Some(m) = memory() else { return Ok(()) };
    if bytes > m.available {
        return Err(crate::error::ErrorKind::OutOfMemory {
            what: what.into(),
            needed: bytes,
            total: m.total,
            available: m.available,
        });
    }
    Ok(())
}
