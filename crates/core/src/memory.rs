//! Giving memory back to the system while a run goes on, so that a picture held between two
//! passes costs less and less as the second pass consumes it, and asking for large pages where
//! such a picture is made. Neither the standard library nor the allocator does this: `madvise`
//! and glibc's `malloc_trim` are called directly (the `libc` crate's declarations), and they
//! are no-ops where they do not exist.

/// Gives back to the system the memory pages lying wholly inside `buf`, whose values are not
/// needed any more (on Linux and Android; a no-op elsewhere, where `MADV_DONTNEED` frees
/// nothing or does not exist): a private anonymous page (any heap buffer) reads as 0
/// afterwards, a fresh zero page faulting in if the buffer is touched again, and a partly
/// covered first or last page stays as it is. Any bit pattern is a valid `u16`, so the buffer
/// stays safe to use and to drop.
pub fn release_pages(buf: &mut [u16]) {
    #[cfg(any(target_os = "linux", target_os = "android"))]
    {
        // SAFETY: `sysconf` has no preconditions.
        #[allow(unsafe_code)]
        let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
        if let Ok(page) = usize::try_from(page) {
            // SAFETY: `MADV_DONTNEED` only replaces the contents of private pages (with
            // zeros), never unmaps them, and every bit pattern is a valid `u16`.
            #[allow(unsafe_code)]
            unsafe {
                advise(buf, page, libc::MADV_DONTNEED);
            }
        }
    }
    #[cfg(not(any(target_os = "linux", target_os = "android")))]
    let _ = buf;
}

/// A zeroed vector of `len` values for a large picture held between two passes, whose pages
/// the kernel is asked to map as transparent huge pages (`MADV_HUGEPAGE`, on Linux and
/// Android; elsewhere a plain zeroed vector). `vec![0; len]` comes from `calloc`, which maps a
/// large block fresh and leaves it untouched, so the advice holds from the first write: a
/// 44 MB half picture then faults in as 22 pages of 2 MiB instead of 11 000 of 4 KiB (4 ms
/// instead of 31–41 ms, on a virtual machine measured here, in the decoders' threads).
/// Where transparent huge pages are off or `never`, the advice is ignored and the vector is
/// as `vec![0; len]` would be.
pub fn zeroed_held(len: usize) -> Vec<u16> {
    let mut buf = vec![0u16; len];
    advise_huge_pages(&mut buf);
    buf
}

/// Asks the kernel to back the 2 MiB-aligned part of `buf` with transparent huge pages
/// (`MADV_HUGEPAGE`; a no-op where it does not exist). The advice changes neither the
/// values nor who may touch them, only how the pages not yet touched fault in; where the
/// kernel refuses it (no huge pages), the pages stay as they are.
pub fn advise_huge_pages<T: Copy>(buf: &mut [T]) {
    // SAFETY: `MADV_HUGEPAGE` neither unmaps pages nor changes their contents.
    #[cfg(any(target_os = "linux", target_os = "android"))]
    #[allow(unsafe_code)]
    unsafe {
        advise(buf, 2 << 20, libc::MADV_HUGEPAGE);
    }
    #[cfg(not(any(target_os = "linux", target_os = "android")))]
    let _ = buf;
}

/// `madvise(advice)` on the `align`-aligned whole blocks lying inside `buf`, its result
/// ignored.
///
/// # Safety
///
/// `advice` must keep the pages mapped and leave every value of `buf` a valid `T`.
#[cfg(any(target_os = "linux", target_os = "android"))]
#[allow(unsafe_code)]
unsafe fn advise<T: Copy>(buf: &mut [T], align: usize, advice: libc::c_int) {
    if align == 0 {
        return;
    }
    let start = buf.as_mut_ptr() as usize;
    let end = start + std::mem::size_of_val(buf);
    let first = start.next_multiple_of(align);
    let last = end / align * align;
    if last > first {
        // SAFETY: [first, last) lies inside `buf` (the pointer is derived from it), which
        // this call borrows mutably, so no one else reads it meanwhile; the advice keeps the
        // pages mapped and their values valid (this function's contract).
        #[allow(unsafe_code)]
        unsafe {
            let at = buf.as_mut_ptr().cast::<u8>().add(first - start);
            libc::madvise(at.cast(), last - first, advice);
        }
    }
}

/// Returns the allocator's free memory to the system (glibc's `malloc_trim`): decoders that
/// allocate on many threads leave freed memory in each thread's arena, where the next stage's
/// threads do not reuse it. A no-op on other C libraries.
pub fn trim_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `malloc_trim` has no preconditions; it only releases free memory.
    #[allow(unsafe_code)]
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn released_pages_read_as_zero_and_the_partial_ends_keep_their_values() {
        let mut buf = vec![7u16; 1 << 20];
        // A range starting and ending inside pages.
        let (a, b) = (1001, (1 << 20) - 999);
        release_pages(&mut buf[a..b]);
        assert!(buf[..a].iter().all(|&v| v == 7), "before the range");
        assert!(buf[b..].iter().all(|&v| v == 7), "after the range");
        let inside = &buf[a..b];
        if cfg!(any(target_os = "linux", target_os = "android")) {
            // Whole pages inside the range are zero (pages of up to 64 KiB), the partial
            // first and last pages not.
            let zeros = inside.iter().filter(|&&v| v == 0).count();
            let page = (64 << 10) / 2;
            assert!(
                zeros >= inside.len() - 2 * page,
                "{zeros} of {}",
                inside.len()
            );
            assert_eq!(inside[0], 7, "the partial first page is kept");
            assert_eq!(inside[inside.len() - 1], 7, "the partial last page is kept");
            assert!(inside.iter().all(|&v| v == 0 || v == 7));
        }
        // Still usable.
        buf.iter_mut().for_each(|v| *v = 3);
        assert!(buf.iter().all(|&v| v == 3));
        release_pages(&mut []);
        trim_heap();
    }

    #[test]
    fn a_held_buffer_is_zero_usable_and_advised_as_huge_pages() {
        let len = 12 << 20; // 24 MiB of u16: several whole 2 MiB pages inside.
        let mut buf = zeroed_held(len);
        assert_eq!(buf.len(), len);
        assert!(buf.iter().all(|&v| v == 0));
        buf.iter_mut().enumerate().for_each(|(i, v)| *v = i as u16);
        assert!(buf.iter().enumerate().all(|(i, &v)| v == i as u16));
        assert!(zeroed_held(0).is_empty());
        advise_huge_pages::<u8>(&mut []);
        // Where the kernel has transparent huge pages, the mapping that holds the buffer's
        // first whole 2 MiB page carries the advice ("hg" among its flags).
        let thp = std::path::Path::new("/sys/kernel/mm/transparent_hugepage/enabled");
        if cfg!(target_os = "linux") && thp.exists() {
            let at = (buf.as_ptr() as usize).next_multiple_of(2 << 20);
            let smaps = std::fs::read_to_string("/proc/self/smaps").unwrap();
            let mut inside = false;
            let mut flags = None;
            for line in smaps.lines() {
                let range = line.split(' ').next().unwrap_or("");
                if let Some((a, b)) = range.split_once('-') {
                    if let (Ok(a), Ok(b)) =
                        (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16))
                    {
                        inside = (a..b).contains(&at);
                        continue;
                    }
                }
                if inside {
                    if let Some(f) = line.strip_prefix("VmFlags:") {
                        flags = Some(f.to_string());
                    }
                }
            }
            let flags = flags.expect("the buffer's mapping is in /proc/self/smaps");
            assert!(flags.split_whitespace().any(|f| f == "hg"), "flags {flags}");
        }
    }
}
