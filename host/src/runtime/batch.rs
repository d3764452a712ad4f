//! Many runs at once: each on a core of its own as one comes free, and the worst figure of
//! a batch with the run it came from (the scored simulator commands' seeds and worlds).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// `f` of each item, on all cores (one item at a time per core, the next free core taking
/// the next item), the results in the items' order: a run's outcome never depends on which
/// core took it or when.
pub fn on_all_cores<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::with_capacity(items.len()));
    std::thread::scope(|scope| {
        for _ in 0..cores.min(items.len()) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else {
                    break;
                };
                let r = f(item);
                results
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((i, r));
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

/// Which end of a figure is the bad one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Worse {
    /// Lower is worse (coverage).
    Lower,
    /// Higher is worse (an error, a time).
    Higher,
}

/// The worst of `figure` over labelled runs, and the label of the first run that had it;
/// `None` for no runs. A NaN is never the worst.
pub fn worst<'a, R>(
    runs: impl IntoIterator<Item = (&'a str, &'a R)>,
    figure: impl Fn(&R) -> f64,
    worse: Worse,
) -> Option<(f64, &'a str)>
where
    R: 'a,
{
    runs.into_iter().map(|(label, r)| (figure(r), label)).fold(
        None,
        |acc: Option<(f64, &str)>, x| match acc {
            Some(b) if x.0.is_nan() => Some(b),
            Some(b)
                if (worse == Worse::Lower && b.0 <= x.0)
                    || (worse == Worse::Higher && b.0 >= x.0) =>
            {
                Some(b)
            }
            _ if x.0.is_nan() => acc,
            _ => Some(x),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_results_come_in_the_items_order_whatever_core_took_each() {
        let items: Vec<u64> = (0..40).collect();
        let out = on_all_cores(&items, |&i| {
            // The early items take longest, so later ones finish first.
            std::thread::sleep(std::time::Duration::from_micros((40 - i) * 200));
            i * i
        });
        assert_eq!(out, items.iter().map(|i| i * i).collect::<Vec<_>>());
        assert!(on_all_cores(&[] as &[u8], |_| 0).is_empty());
    }

    #[test]
    fn the_worst_is_the_first_run_at_the_bad_end_and_never_a_nan() {
        let runs = [("a", 0.9), ("b", 0.97), ("c", 0.9), ("d", f64::NAN)];
        let it = || runs.iter().map(|(l, v)| (*l, v));
        assert_eq!(worst(it(), |v| *v, Worse::Lower), Some((0.9, "a")));
        assert_eq!(worst(it(), |v| *v, Worse::Higher), Some((0.97, "b")));
        assert_eq!(
            worst(std::iter::empty::<(&str, &f64)>(), |v| *v, Worse::Higher),
            None
        );
    }
}
