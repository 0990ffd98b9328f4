//! Byte-mutation fuzzing of the parsers, driven by proptest (cargo-fuzz needs a nightly
//! compiler): each case starts from a real, valid input and applies one to four mutations
//! (a byte range overwritten, deleted or inserted, the input truncated, and for text formats a
//! number replaced by a hostile one or a structural token inserted), then runs the parser on
//! the result in a thread of its own. The case fails when the parser panics, runs past the
//! target's time bound, or allocates more than [`ALLOC_LIMIT`] at once or live; an error
//! return is the expected outcome and only has to say something.
//!
//! Mutation sites favour the head and the tail of the input (a third of them each): the
//! structure of the binary formats (ONNX graph and metadata, MCAP header and summary) lies
//! there, around bulk data that a random site mostly hits.
//!
//! Shared by the fuzz tests of tgmp-core and tgmp-runtime (included with `#[path]`); a test
//! binary that includes it installs its allocation-counting allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};

/// Most bytes one case may allocate in one request or hold live at once (512 MiB); a single
/// request above [`REFUSE`] is refused outright, so that a length field that asks for
/// gigabytes aborts the test instead of exhausting the machine.
pub const ALLOC_LIMIT: usize = 512 << 20;

/// Requests above this size (4 GiB) fail (the process aborts unless the caller handles it).
const REFUSE: usize = 4 << 30;

/// Numbers that stress a parser's numeric handling, in place of a number of the input.
pub const HOSTILE_NUMBERS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e999",
    "-1e999",
    "-1",
    "0",
    "-0",
    "1e-400",
    "99999999999999999999",
    "-99999999999999999999",
    "18446744073709551616",
    "4294967296",
    "9223372036854775807",
];

/// Structural tokens of the text formats (XML, TOML, JSON) inserted at random.
const TEXT_TOKENS: &[&str] = &[
    "<",
    ">",
    "/>",
    "</robot>",
    "<joint>",
    "<link name=\"x\"/>",
    "\"",
    "'",
    "=",
    "[",
    "]",
    "[[a]]",
    "{",
    "}",
    ":",
    ",",
    "\n",
    "\"\"\"",
    "null",
    "true",
    "[]",
    "{}",
    "<!--",
    "&amp;",
    "\u{0}",
    "\u{feff}",
    "é",
];

/// Byte patterns that stress length and count fields of the binary formats (little-endian
/// integers, protobuf varints).
const BINARY_TOKENS: &[&[u8]] = &[
    &[0xff; 8],
    &[0xff, 0xff, 0xff, 0x7f],
    &[0, 0, 0, 0, 0, 1, 0, 0],
    &[0, 0, 0, 0x40, 0, 0, 0, 0],
    &[0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01],
    &[0x80; 10],
    &[0xff, 0xff, 0xff, 0xff, 0x0f],
    &[0; 8],
];

/// A site in the input: within the first or last 4 KiB, or anywhere.
#[derive(Debug, Clone, Copy)]
pub struct Site {
    region: u8,
    offset: usize,
}

impl Site {
    fn resolve(self, len: usize) -> usize {
        if len == 0 {
            return 0;
        }
        let window = len.min(4096);
        match self.region {
            0 => self.offset % window,
            1 => len - 1 - self.offset % window,
            _ => self.offset % len,
        }
    }
}

/// One mutation of an input.
#[derive(Debug, Clone)]
pub enum Mutation {
    /// Bytes written over those at the site (the input grows when they run past its end).
    Overwrite(Site, Vec<u8>),
    /// Up to `n` bytes removed from the site on.
    Delete(Site, usize),
    /// Bytes inserted at the site.
    Insert(Site, Vec<u8>),
    /// The input cut at the site.
    Truncate(Site),
    /// A binary length or count pattern written over the bytes at the site.
    Binary(Site, usize),
    /// A structural token inserted at the site.
    Token(Site, usize),
    /// The `nth` (modulo their count) number of the text replaced by a hostile one.
    Number(usize, usize),
}

fn site() -> impl Strategy<Value = Site> {
    (0u8..3, any::<usize>()).prop_map(|(region, offset)| Site { region, offset })
}

fn mutation(text: bool) -> BoxedStrategy<Mutation> {
    let common = prop_oneof![
        (site(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(s, b)| Mutation::Overwrite(s, b)),
        (site(), 1usize..64).prop_map(|(s, n)| Mutation::Delete(s, n)),
        (site(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(s, b)| Mutation::Insert(s, b)),
        site().prop_map(Mutation::Truncate),
        (site(), 0..BINARY_TOKENS.len()).prop_map(|(s, k)| Mutation::Binary(s, k)),
    ];
    if text {
        prop_oneof![
            2 => common,
            2 => (site(), 0..TEXT_TOKENS.len()).prop_map(|(s, k)| Mutation::Token(s, k)),
            3 => (any::<usize>(), 0..HOSTILE_NUMBERS.len())
                .prop_map(|(n, k)| Mutation::Number(n, k)),
        ]
        .boxed()
    } else {
        common.boxed()
    }
}

/// One to four mutations; `text` adds the token and number mutations of the text formats.
pub fn mutations(text: bool) -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(mutation(text), 1..=4)
}

/// The byte ranges of the numbers of a text: a digit run with its sign, fraction and exponent.
fn numbers(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts = bytes[i].is_ascii_digit()
            && (i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_'));
        if !starts {
            i += 1;
            continue;
        }
        let start = if i > 0 && bytes[i - 1] == b'-' {
            i - 1
        } else {
            i
        };
        let mut end = i;
        while end < bytes.len()
            && (bytes[end].is_ascii_digit()
                || matches!(bytes[end], b'.' | b'e' | b'E')
                || (matches!(bytes[end], b'-' | b'+') && matches!(bytes[end - 1], b'e' | b'E')))
        {
            end += 1;
        }
        out.push((start, end));
        i = end;
    }
    out
}

/// `input` with `mutations` applied in turn.
pub fn apply(input: &[u8], mutations: &[Mutation]) -> Vec<u8> {
    let mut bytes = input.to_vec();
    for m in mutations {
        match m {
            Mutation::Overwrite(s, b) => overwrite(&mut bytes, *s, b),
            Mutation::Delete(s, n) => {
                let at = s.resolve(bytes.len());
                let end = (at + n).min(bytes.len());
                bytes.drain(at..end);
            }
            Mutation::Insert(s, b) => {
                let at = s.resolve(bytes.len());
                bytes.splice(at..at, b.iter().copied());
            }
            Mutation::Truncate(s) => bytes.truncate(s.resolve(bytes.len())),
            Mutation::Binary(s, k) => {
                overwrite(&mut bytes, *s, BINARY_TOKENS[*k]);
            }
            Mutation::Token(s, k) => {
                let at = s.resolve(bytes.len());
                bytes.splice(at..at, TEXT_TOKENS[*k].bytes());
            }
            Mutation::Number(n, k) => {
                let found = numbers(&bytes);
                if !found.is_empty() {
                    let (start, end) = found[n % found.len()];
                    bytes.splice(start..end, HOSTILE_NUMBERS[*k].bytes());
                }
            }
        }
    }
    bytes
}

fn overwrite(bytes: &mut Vec<u8>, site: Site, with: &[u8]) {
    let at = site.resolve(bytes.len());
    let end = (at + with.len()).min(bytes.len());
    bytes.splice(at..end, with.iter().copied());
}

/// What [`run`] measured over the cases of one target.
#[derive(Debug, Default)]
struct Totals {
    cases: u32,
    errors: u32,
    slowest: Duration,
    peak: usize,
}

/// Runs `parse` on mutated copies of `seed` (text mutations too when `text`), as
/// [`run_cases`] does.
pub fn run<E: std::fmt::Display>(
    target: &str,
    seed: &[u8],
    text: bool,
    cases: u32,
    bound: Duration,
    parse: impl Fn(Vec<u8>) -> Result<(), E> + Send + Sync + Clone + 'static,
) {
    let seed = std::sync::Arc::new(seed.to_vec());
    run_cases(target, mutations(text), cases, bound, move |m| {
        parse(apply(&seed, &m))
    });
}

/// Runs `case` on values of `strategy`, each in a thread of its own, failing on a panic, a
/// case slower than `bound`, an allocation over [`ALLOC_LIMIT`], or an error whose message is
/// empty. `cases` is the default number of cases; `PROPTEST_CASES` overrides it. Prints the
/// cases run, how many were refused (an error), the slowest case and the largest allocation
/// peak.
pub fn run_cases<S, E>(
    target: &str,
    strategy: S,
    cases: u32,
    bound: Duration,
    case: impl Fn(S::Value) -> Result<(), E> + Send + Sync + Clone + 'static,
) where
    S: Strategy,
    S::Value: Send + 'static,
    E: std::fmt::Display,
{
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(cases);
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    let totals = std::sync::Mutex::new(Totals::default());
    let start = Instant::now();
    let result = TestRunner::new(config).run(&strategy, |value| {
        let case = case.clone();
        let (outcome, took, peak) = bounded(bound, move || case(value).map_err(|e| e.to_string()))
            .map_err(TestCaseError::fail)?;
        let mut t = totals.lock().unwrap();
        t.cases += 1;
        t.slowest = t.slowest.max(took);
        t.peak = t.peak.max(peak);
        if let Err(message) = outcome {
            t.errors += 1;
            prop_assert!(!message.trim().is_empty(), "an error without a message");
        }
        Ok(())
    });
    let t = totals.into_inner().unwrap();
    eprintln!(
        "{target}: {} cases ({} refused) in {:.1} s, slowest {:.0} ms, largest allocation \
         peak {:.1} MiB",
        t.cases,
        t.errors,
        start.elapsed().as_secs_f64(),
        t.slowest.as_secs_f64() * 1e3,
        t.peak as f64 / f64::from(1 << 20),
    );
    if let Err(e) = result {
        panic!("{target}: {e}");
    }
}

/// Runs `f` in a new thread: its result, time and allocation peak, or why it failed (a panic,
/// more than `bound`, an allocation over [`ALLOC_LIMIT`]).
pub fn bounded<T: Send + 'static>(
    bound: Duration,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<(T, Duration, usize), String> {
    let (send, recv) = mpsc::channel();
    std::thread::spawn(move || {
        let start = Instant::now();
        let out = f();
        let _ = send.send((out, start.elapsed(), PEAK.with(Cell::get)));
    });
    match recv.recv_timeout(bound) {
        Ok((out, took, peak)) if peak <= ALLOC_LIMIT => Ok((out, took, peak)),
        Ok((_, _, peak)) => Err(format!(
            "allocated {:.1} MiB at once, more than {} MiB",
            peak as f64 / f64::from(1 << 20),
            ALLOC_LIMIT >> 20
        )),
        Err(mpsc::RecvTimeoutError::Timeout) => Err(format!("ran for more than {bound:?}")),
        Err(mpsc::RecvTimeoutError::Disconnected) => Err("panicked".into()),
    }
}

thread_local! {
    /// Bytes this thread has allocated and not freed (frees on other threads make it
    /// approximate).
    static LIVE: Cell<usize> = const { Cell::new(0) };
    /// The most of [`LIVE`], or of one request, this thread has reached.
    static PEAK: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting each thread's live bytes and peak, and refusing requests
/// above [`REFUSE`].
pub struct Counting;

fn grew(by: usize) {
    let _ = LIVE.try_with(|live| {
        let now = live.get().saturating_add(by);
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now).max(by)));
    });
}

fn shrank(by: usize) {
    let _ = LIVE.try_with(|live| live.set(live.get().saturating_sub(by)));
}

// SAFETY: every call forwards to `System` with the caller's layout; the counters are
// const-initialised thread-locals without destructors, which do not allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        if layout.size() > REFUSE {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's contract for `alloc`.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        if layout.size() > REFUSE {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's contract for `alloc_zeroed`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        shrank(layout.size());
        // SAFETY: the caller's contract for `dealloc`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > REFUSE {
            grew(new_size);
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's contract for `realloc`.
        let out = unsafe { System.realloc(ptr, layout, new_size) };
        if !out.is_null() {
            shrank(layout.size());
            grew(new_size);
        }
        out
    }
}
