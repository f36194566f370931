//! Process-wide memory allocator settings.

/// Keep freed memory in the process for reuse instead of handing it back to the kernel.
///
/// glibc serves large blocks with fresh memory maps and trims the heap when its top is free, so
/// the tensors a training step frees are unmapped and the next step's page-fault back in and are
/// zeroed by the kernel again: measured 15 % of a DBSoC training step (116 → 137 sequences/s in
/// `benches/dbsoc_train.rs`, both thresholds needed; either alone gained nothing). Raising both
/// thresholds to 256 MiB keeps those blocks, and peak memory stays what a step needs. Ingest
/// has the same pattern (each batch's columns are freed by the writer thread and the next
/// batch's allocated afresh): page faults were a fifth of its decoding thread, and IRL too
/// (each iteration's rewards, 6.7 MB per state or 60 MB per pair, and visitations, 13 MB, at
/// the thesis' size). Called by the dbsoc, irl and ingest paths (once set, for the rest of the
/// process). Idempotent; a no-op off glibc.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        const THRESHOLD: libc::c_int = 256 << 20;
        // SAFETY: mallopt only changes the allocator's tuning parameters.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, THRESHOLD);
            libc::mallopt(libc::M_TRIM_THRESHOLD, THRESHOLD);
        }
    }
}
