//! The heap keeps what it frees: glibc's malloc hands every large block back to the kernel
//! (`mmap` above 128 KiB by default, and trims the heap top), so a process that allocates
//! the same few-megabyte buffers on every call — a network's layers, a camera frame — takes
//! a fresh page fault on every page of every call. Measured on the 16-rotation forward and a
//! training step (`inference/examples/profile_light`, `perf stat`, 2026-12-15): 552 k page
//! faults and 3.9 s of CPU time against 66 k and 3.2 s with the settings below.

/// Largest allocation the heap serves itself (bytes): glibc's ceiling for the threshold
/// (32 MiB on 64-bit); larger blocks still go to `mmap`.
const MMAP_THRESHOLD_BYTES: i32 = 32 << 20;
/// Free memory at the heap top kept before trimming (bytes).
const TRIM_THRESHOLD_BYTES: i32 = 1 << 30;
/// Arenas: one. glibc gives threads arenas of their own, whose heaps do not keep what the
/// settings above keep: a network run on rayon's threads (densenet121's view groups side by
/// side) took its maps fresh from the kernel there. Measured in `qpick bench --quick --full
/// --only fcn` (2026-12-21): `fcn_densenet121_forward_16_rotations` 2.02 s with the default
/// arenas, 1.22 s with one (its network-only row 1.35 / 1.21 s).
const ARENAS: i32 = 1;

/// Asks the allocator to keep freed memory for reuse (glibc only; elsewhere nothing), once at
/// a process's start, before it starts threads. Returns whether every setting was taken.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes allocator parameters from plain integers, and
        // glibc's takes the arena locks (safe beside threads that allocate).
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1
                && libc::mallopt(libc::M_ARENA_MAX, ARENAS) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_allocator_takes_the_settings_where_it_is_glibc() {
        let taken = super::keep_freed_memory();
        assert_eq!(taken, cfg!(all(target_os = "linux", target_env = "gnu")));
        // Allocating and freeing a block over the default threshold still works.
        let v = vec![1u8; 8 << 20];
        assert_eq!(v.iter().map(|&b| b as usize).sum::<usize>(), 8 << 20);
    }
}
