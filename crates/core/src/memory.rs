//! Giving memory back to the system while a run goes on, so that a picture held between two
//! passes costs less and less as the second pass consumes it. Neither the standard library nor
//! the allocator does this: `madvise` and glibc's `malloc_trim` are called directly (the
//! `libc` crate's declarations), and both are no-ops where they do not exist.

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
        let Ok(page) = usize::try_from(page) else {
            return;
        };
        if page == 0 {
            return;
        }
        let start = buf.as_mut_ptr() as usize;
        let end = start + std::mem::size_of_val(buf);
        let first = start.next_multiple_of(page);
        let last = end / page * page;
        if last > first {
            // SAFETY: [first, last) lies inside `buf` (the pointer is derived from it), which
            // this call borrows mutably, so no one else reads it meanwhile; `MADV_DONTNEED`
            // only replaces the contents of private pages (with zeros), never unmaps them,
            // and every bit pattern is a valid `u16`.
            #[allow(unsafe_code)]
            unsafe {
                let at = buf.as_mut_ptr().cast::<u8>().add(first - start);
                libc::madvise(at.cast(), last - first, libc::MADV_DONTNEED);
            }
        }
    }
    #[cfg(not(any(target_os = "linux", target_os = "android")))]
    let _ = buf;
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
}
