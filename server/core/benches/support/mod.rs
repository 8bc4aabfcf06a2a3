//! What the benchmarks share.

use std::cell::RefCell;
use std::time::{Duration, Instant};

use criterion::Criterion;

/// Runs `f` under criterion and prints the median time per call over the samples.
#[allow(dead_code)] // not every bench has a use for it
pub fn bench_median<T>(c: &mut Criterion, name: &str, mut f: impl FnMut() -> T) {
    bench_median_with_setup(c, name, || (), |()| f());
}

/// Like [`bench_median`], with an untimed `setup` before every call (e.g. cloning a map).
pub fn bench_median_with_setup<S, T>(
    c: &mut Criterion,
    name: &str,
    mut setup: impl FnMut() -> S,
    mut f: impl FnMut(S) -> T,
) {
    let samples = RefCell::new(Vec::new());
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let input = setup();
                let start = Instant::now();
                std::hint::black_box(f(input));
                total += start.elapsed();
            }
            samples.borrow_mut().push(total / iters as u32);
            total
        })
    });
    let mut s: Vec<Duration> = samples.into_inner();
    if s.is_empty() {
        return; // filtered out on the command line
    }
    s.sort();
    let median = s[s.len() / 2];
    println!(
        "{name}: median {:.3} ms per call over {} samples",
        median.as_secs_f64() * 1e3,
        s.len()
    );
}
