//! `eval --shard I/N`: a deterministic share of a split, balanced by input size. The largest
//! sequence goes first to the shard with the least bytes so far (ties: the lower shard, then the
//! earlier sequence), so every shard of a job array computes the same assignment from the same
//! files without talking to the others.

use crate::error::{Error, Result};

/// `I/N` with `0 ≤ I < N`.
pub fn parse(spec: &str) -> Result<(usize, usize)> {
    let bad = || Error::Usage(format!("--shard {spec:?}: expected I/N with 0 <= I < N (e.g. 0/4)"));
    let (i, n) = spec.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) =
        (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// Indices (into `sizes`, ascending) of the items shard `i` of `n` takes.
pub fn assign(sizes: &[u64], i: usize, n: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by(|&a, &b| sizes[b].cmp(&sizes[a]).then(a.cmp(&b)));
    let mut load = vec![0u128; n];
    let mut mine = Vec::new();
    for idx in order {
        // Every item counts at least 1 so that size-less sequences still spread evenly.
        let s = (0..n).min_by_key(|&s| (load[s], s)).unwrap_or(0);
        load[s] += u128::from(sizes[idx].max(1));
        if s == i {
            mine.push(idx);
        }
    }
    mine.sort_unstable();
    mine
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_split_and_balance_bytes() {
        let sizes = [100, 5, 60, 40, 0, 0, 55];
        let parts: Vec<Vec<usize>> = (0..3).map(|i| assign(&sizes, i, 3)).collect();
        let mut all: Vec<usize> = parts.concat();
        all.sort_unstable();
        assert_eq!(all, (0..sizes.len()).collect::<Vec<_>>());
        assert_eq!(parts[0], vec![0]); // 100 alone
        assert_eq!(parts[1], vec![1, 2, 4, 5]); // 60 + 5 + the empty ones
        assert_eq!(parts[2], vec![3, 6]); // 55 + 40
    }

    #[test]
    fn bad_specs_are_usage_errors() {
        assert_eq!(parse("1/3").unwrap(), (1, 3));
        for s in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(matches!(parse(s), Err(Error::Usage(_))), "{s}");
        }
    }
}
