//! A file read a few blocks ahead of its reader, on a thread of its own.
//!
//! Copying a file out of the page cache (`read`) took half of a streamed Radiance pass 1 on
//! one core while the other idled (issue #15): the reader walks a scanline while the next
//! blocks are copied. Written here because the standard library's `BufReader` reads on the
//! caller's thread, and no small crate reads ahead on another.

use std::io::{self, Read};
use std::sync::mpsc;

/// Bytes a block holds: the size of the Radiance reader's own buffer, so that one block
/// fills it with one copy.
const BLOCK: usize = 1 << 18;

/// Blocks read and not yet taken, at most.
const AHEAD: usize = 4;

/// A reader that reads its source on a thread of its own, up to four blocks ahead, and
/// hands back what it read, errors included, in order.
///
/// The thread ends at the end of the source, at an error, or once the `ReadAhead` is dropped
/// (after the read it is in). Where the system will not start a thread, the source is read
/// directly.
pub struct ReadAhead<R> {
    state: State<R>,
}

enum State<R> {
    Thread {
        blocks: mpsc::Receiver<io::Result<Vec<u8>>>,
        /// Blocks taken and spent, for the thread to fill again.
        spent: mpsc::Sender<Vec<u8>>,
        block: Vec<u8>,
        pos: usize,
        /// The source has ended or failed: nothing more comes.
        done: bool,
    },
    Direct(R),
}

impl<R: Read + Send + 'static> ReadAhead<R> {
    /// Starts reading `source` ahead.
    pub fn new(source: R) -> Self {
        let (to_reader, blocks) = mpsc::sync_channel(AHEAD);
        let (spent, spent_rx) = mpsc::channel::<Vec<u8>>();
        // The source goes to the thread once it has started: if it cannot start, the source
        // is still here, and is read directly.
        let (give, source_rx) = mpsc::channel::<R>();
        let started = std::thread::Builder::new()
            .name("hdrtm-read".into())
            .spawn(move || {
                let Ok(mut source) = source_rx.recv() else {
                    return;
                };
                // The bytes read, then the error or the end (an empty block) if any.
                loop {
                    let mut block = spent_rx.try_recv().unwrap_or_default();
                    block.resize(BLOCK, 0);
                    let (n, error) = fill(&mut source, &mut block);
                    block.truncate(n);
                    if n > 0 && to_reader.send(Ok(block)).is_err() {
                        return;
                    }
                    if let Some(e) = error {
                        let _ = to_reader.send(Err(e));
                        return;
                    }
                    if n < BLOCK {
                        let _ = to_reader.send(Ok(Vec::new()));
                        return;
                    }
                }
            });
        if started.is_err() {
            return ReadAhead {
                state: State::Direct(source),
            };
        }
        // The thread is waiting for it, and cannot have dropped the receiver.
        let _ = give.send(source);
        ReadAhead {
            state: State::Thread {
                blocks,
                spent,
                block: Vec::new(),
                pos: 0,
                done: false,
            },
        }
    }
}

/// Reads into `block` until it is full, the source ends or fails: the bytes read, and the
/// error if it failed.
fn fill(source: &mut impl Read, block: &mut [u8]) -> (usize, Option<io::Error>) {
    let mut n = 0;
    while n < block.len() {
        match source.read(&mut block[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return (n, Some(e)),
        }
    }
    (n, None)
}

impl<R: Read> Read for ReadAhead<R> {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        let (blocks, spent, block, pos, done) = match &mut self.state {
            State::Direct(source) => return source.read(out),
            State::Thread {
                blocks,
                spent,
                block,
                pos,
                done,
            } => (blocks, spent, block, pos, done),
        };
        if out.is_empty() {
            return Ok(0);
        }
        while *pos == block.len() {
            if *done {
                return Ok(0);
            }
            let next = match blocks.recv() {
                Ok(Ok(next)) => next,
                Ok(Err(e)) => {
                    *done = true;
                    return Err(e);
                }
                Err(mpsc::RecvError) => {
                    *done = true;
                    return Err(io::Error::other("the read-ahead thread stopped"));
                }
            };
            // An empty block is the end.
            *done = next.is_empty();
            let old = std::mem::replace(block, next);
            let _ = spent.send(old);
            *pos = 0;
        }
        let n = out.len().min(block.len() - *pos);
        out[..n].copy_from_slice(&block[*pos..*pos + n]);
        *pos += n;
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A source that hands out `data` in reads of at most `step` bytes, then fails with
    /// `fail` if given, else ends.
    struct Trickle {
        data: Vec<u8>,
        at: usize,
        step: usize,
        fail: Option<io::ErrorKind>,
        interrupted: Option<usize>,
    }

    impl Read for Trickle {
        fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
            if self.at == self.data.len() {
                return match self.fail.take() {
                    Some(kind) => Err(io::Error::new(kind, "the disk went away")),
                    None => Ok(0),
                };
            }
            // An interruption now and then (once at each place), which must be retried, not
            // passed on.
            if self.at % 7 == 3 && self.interrupted != Some(self.at) {
                self.interrupted = Some(self.at);
                return Err(io::ErrorKind::Interrupted.into());
            }
            let n = self.step.min(out.len()).min(self.data.len() - self.at);
            out[..n].copy_from_slice(&self.data[self.at..self.at + n]);
            self.at += n;
            Ok(n)
        }
    }

    fn bytes(n: usize) -> Vec<u8> {
        (0..n).map(|i| (i * 31 + i / 251) as u8).collect()
    }

    /// Every byte in order, whatever the sizes of the source's reads and of the caller's,
    /// at the ends of blocks too (a source of exactly one or two blocks, one byte more or
    /// less).
    #[test]
    fn the_bytes_come_in_order_then_the_end() {
        for n in [
            0,
            1,
            1000,
            BLOCK - 1,
            BLOCK,
            BLOCK + 1,
            2 * BLOCK,
            5 * BLOCK + 17,
        ] {
            for (step, chunk) in [(usize::MAX, 1 << 18), (4096, 1000), (77_777, 3)] {
                if chunk == 3 && n > 2 * BLOCK {
                    continue;
                }
                let data = bytes(n);
                let source = Trickle {
                    data: data.clone(),
                    at: 0,
                    step,
                    fail: None,
                    interrupted: None,
                };
                let mut r = ReadAhead::new(source);
                let mut got = Vec::new();
                let mut buf = vec![0u8; chunk];
                loop {
                    let k = r.read(&mut buf).unwrap();
                    if k == 0 {
                        break;
                    }
                    got.extend_from_slice(&buf[..k]);
                }
                assert!(
                    got == data,
                    "{n} bytes, reads of {step}, taken {chunk} at a time"
                );
                // The end stays the end.
                assert_eq!(r.read(&mut buf).unwrap(), 0);
            }
        }
    }

    /// A failing source: every byte before the failure, then its error, then nothing.
    #[test]
    fn an_error_comes_after_the_bytes_before_it() {
        for n in [0, 10, BLOCK, BLOCK + 10] {
            let data = bytes(n);
            let source = Trickle {
                data: data.clone(),
                at: 0,
                step: 5000,
                fail: Some(io::ErrorKind::PermissionDenied),
                interrupted: None,
            };
            let mut r = ReadAhead::new(source);
            let mut got = Vec::new();
            let err = loop {
                let mut buf = vec![0u8; 3000];
                match r.read(&mut buf) {
                    Ok(0) => panic!("{n}: ended without the error"),
                    Ok(k) => got.extend_from_slice(&buf[..k]),
                    Err(e) => break e,
                }
            };
            assert_eq!(err.kind(), io::ErrorKind::PermissionDenied, "{n}");
            assert!(got == data, "{n}: {} bytes before the error", got.len());
            assert_eq!(r.read(&mut [0u8; 10]).unwrap(), 0);
        }
    }

    /// A source that says when it is dropped.
    struct Watched(Trickle, std::sync::mpsc::Sender<()>);

    impl Read for Watched {
        fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
            self.0.read(out)
        }
    }

    impl Drop for Watched {
        fn drop(&mut self) {
            let _ = self.1.send(());
        }
    }

    /// Dropped before the end: the thread stops (its next send fails) and drops the source
    /// (the file closes), without reading the rest.
    #[test]
    fn dropping_it_early_stops_the_thread() {
        let (tx, dropped) = std::sync::mpsc::channel();
        let source = Trickle {
            data: bytes(20 * BLOCK),
            at: 0,
            step: usize::MAX,
            fail: None,
            interrupted: None,
        };
        let mut r = ReadAhead::new(Watched(source, tx));
        assert_eq!(r.read(&mut [0u8; 100]).unwrap(), 100);
        drop(r);
        let wait = std::time::Duration::from_secs(60);
        assert!(
            dropped.recv_timeout(wait).is_ok(),
            "the source was not dropped"
        );
    }
}
