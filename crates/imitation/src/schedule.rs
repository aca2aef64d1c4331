//! Longest first: a round's runs handed to the pool's threads one at a time, the longest
//! expected run first, each to the next thread that is free (list scheduling in the
//! order of decreasing cost, Graham's LPT rule).
//!
//! Why: a round has few runs for its threads (the thesis's 9 on 2 cores), and a run
//! cannot be split, so the round ends when its last run does. `par_iter` splits the list
//! in halves by position, blind to lengths: the round's tracks come in file order, so a
//! thread could take the short training track's runs and then wait while the other
//! drove the two long ones (`lanekeep bench loop` measured about a tenth of the round's
//! thread time idle). Taking the longest first leaves the short runs to fill the gaps at
//! the end.
//!
//! Which thread drives a run, and when, changes no result: each run has its own seed and
//! state, and its frames do not depend on which renderer drew them. Results come back in
//! the items' order.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The order in which [`map_longest_first`] starts `costs`' items: decreasing cost,
/// ties (and NaN costs, which sort last) in the items' order.
pub fn longest_first_order(costs: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..costs.len()).collect();
    let key = |i: usize| {
        let c = costs[i];
        if c.is_nan() { f64::NEG_INFINITY } else { c }
    };
    order.sort_by(|&a, &b| key(b).total_cmp(&key(a)).then(a.cmp(&b)));
    order
}

/// `f` on every item, on the current rayon pool, started in [`longest_first_order`] of
/// `cost`, each by the first thread that is free; the results in the items' order.
///
/// After an error no further item is started; the error returned is that of the first
/// item (in the items' order) that failed. A panic in `f` is passed on to the caller.
pub fn map_longest_first<T, R, E>(
    items: &[T],
    cost: impl Fn(&T) -> f64,
    f: impl Fn(&T) -> Result<R, E> + Sync,
) -> Result<Vec<R>, E>
where
    T: Sync,
    R: Send,
    E: Send,
{
    let costs: Vec<f64> = items.iter().map(&cost).collect();
    let order = longest_first_order(&costs);
    let slots: Vec<Mutex<Option<Result<R, E>>>> = items.iter().map(|_| Mutex::new(None)).collect();
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let work = || {
        while !failed.load(Ordering::Relaxed) {
            let k = next.fetch_add(1, Ordering::Relaxed);
            let Some(&i) = order.get(k) else { break };
            let out = f(&items[i]);
            if out.is_err() {
                failed.store(true, Ordering::Relaxed);
            }
            *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(out);
        }
    };
    let workers = rayon::current_num_threads().min(items.len());
    if workers <= 1 {
        work();
    } else {
        rayon::scope(|s| {
            for _ in 1..workers {
                s.spawn(|_| work());
            }
            work();
        });
    }
    let mut out = Vec::with_capacity(items.len());
    for slot in slots {
        match slot.into_inner().unwrap_or_else(|e| e.into_inner()) {
            Some(Ok(r)) => out.push(r),
            Some(Err(e)) => return Err(e),
            // Not started because an item failed; its error comes later in the items'
            // order.
            None => {}
        }
    }
    assert_eq!(
        out.len(),
        items.len(),
        "an item was left out though none failed"
    );
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_longest_go_first_and_ties_keep_their_order() {
        assert_eq!(
            longest_first_order(&[1925.0, 1925.0, 1448.0, 1939.0, f64::NAN, 1939.0]),
            vec![3, 5, 0, 1, 2, 4]
        );
        assert!(longest_first_order(&[]).is_empty());
    }

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
    }

    #[test]
    fn one_thread_starts_them_in_longest_first_order_and_returns_them_in_theirs() {
        let started = Mutex::new(Vec::new());
        let items = [3.0, 9.0, 1.0, 9.0, 5.0];
        let out: Vec<f64> = pool(1)
            .install(|| {
                map_longest_first(
                    &items,
                    |&c| c,
                    |&c| {
                        started.lock().unwrap().push(c);
                        Ok::<_, ()>(c * 2.0)
                    },
                )
            })
            .unwrap();
        assert_eq!(out, vec![6.0, 18.0, 2.0, 18.0, 10.0]);
        assert_eq!(started.into_inner().unwrap(), vec![9.0, 9.0, 5.0, 3.0, 1.0]);
    }

    /// Both threads are busy from the start, with the two longest runs: the longest
    /// waits (10 s at most) for the second longest to start beside it.
    #[test]
    fn two_threads_start_the_two_longest_side_by_side() {
        use std::sync::mpsc;
        use std::time::Duration;
        let (tx, rx) = mpsc::channel::<()>();
        let (tx, rx) = (Mutex::new(tx), Mutex::new(rx));
        let started = Mutex::new(Vec::new());
        // The tracks' lengths in file order, three runs each.
        let items: Vec<u32> = [1925u32, 1448, 1939]
            .iter()
            .enumerate()
            .flat_map(|(t, &m)| (0..3).map(move |r| m * 10 + (t as u32) * 3 + r))
            .collect();
        let out = pool(2)
            .install(|| {
                map_longest_first(
                    &items,
                    |&m| f64::from(m),
                    |&m| {
                        started.lock().unwrap().push(m);
                        if m == items[8] {
                            // The longest: the second longest must start meanwhile.
                            let ok = rx.lock().unwrap().recv_timeout(Duration::from_secs(10));
                            ok.map_err(|_| "the second longest did not start beside it")?;
                        } else if m == items[7] {
                            tx.lock().unwrap().send(()).unwrap();
                        }
                        Ok::<_, &str>(m)
                    },
                )
            })
            .unwrap();
        assert_eq!(out, items, "results in the items' order");
        let started = started.into_inner().unwrap();
        let mut first_two = started[..2].to_vec();
        first_two.sort_unstable();
        assert_eq!(first_two, vec![items[7], items[8]], "{started:?}");
        // The short track's runs start last.
        let mut last_three = started[6..].to_vec();
        last_three.sort_unstable();
        assert_eq!(last_three, items[3..6].to_vec(), "{started:?}");
    }

    #[test]
    fn the_first_error_in_the_items_order_is_returned_and_no_run_starts_after_one() {
        let started = AtomicUsize::new(0);
        let items = [1u32, 2, 3, 4, 5, 6];
        let err = pool(1)
            .install(|| {
                map_longest_first(
                    &items,
                    |&i| f64::from(i),
                    |&i| {
                        started.fetch_add(1, Ordering::Relaxed);
                        if i == 5 || i == 2 { Err(i) } else { Ok(i) }
                    },
                )
            })
            .unwrap_err();
        // Longest first: 6 runs, 5 fails, nothing more starts.
        assert_eq!(err, 5);
        assert_eq!(started.load(Ordering::Relaxed), 2);
        let both = pool(1).install(|| {
            map_longest_first(
                &items,
                |&i| -f64::from(i),
                |&i| {
                    if i == 5 || i == 2 { Err(i) } else { Ok(i) }
                },
            )
        });
        assert_eq!(both.unwrap_err(), 2);
    }
}
