//! Lists per bucket packed in one array (compressed rows), as the item
//! buffer keeps its tiles' lists and the light buffer its cells': bucket
//! `k`'s list is `entries[start[k]..start[k + 1]]`. Owns the packing (count,
//! then place, keeping the items' order in every list); must not decide
//! which buckets an item goes in.

/// The lists of `buckets` buckets: every item of `items`, in order, as
/// `entry(item)`, in each bucket `each(item, put)` puts it in (`put(k)`,
/// `k < buckets`). Returns `(start, entries)`, `start` of `buckets + 1`.
pub fn packed<I, T: Copy>(
    buckets: usize,
    items: &[I],
    entry: impl Fn(&I) -> T,
    each: impl Fn(&I, &mut dyn FnMut(usize)),
) -> (Vec<u32>, Vec<T>) {
    let mut start = vec![0u32; buckets + 1];
    for item in items {
        each(item, &mut |k| start[k + 1] += 1);
    }
    for k in 0..buckets {
        start[k + 1] += start[k];
    }
    let Some(first) = items.first() else {
        return (start, Vec::new());
    };
    let mut fill: Vec<u32> = start[..buckets].to_vec();
    let mut entries = vec![entry(first); start[buckets] as usize];
    for item in items {
        let e = entry(item);
        each(item, &mut |k| {
            entries[fill[k] as usize] = e;
            fill[k] += 1;
        });
    }
    (start, entries)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bucket_lists_its_items_in_their_order() {
        // Proves: item n goes in buckets n % 3 and (n + 1) % 3 (once when
        // equal), each list keeps the items' order, and empty input or
        // buckets give empty lists.
        let items: Vec<u32> = (0..10).collect();
        let (start, entries) = packed(
            4,
            &items,
            |&n| n * 10,
            |&n, put| {
                put((n % 3) as usize);
                if (n + 1) % 3 != n % 3 {
                    put(((n + 1) % 3) as usize);
                }
            },
        );
        assert_eq!(start.len(), 5);
        let list = |k: usize| &entries[start[k] as usize..start[k + 1] as usize];
        for k in 0..3u32 {
            let want: Vec<u32> = items
                .iter()
                .filter(|&&n| n % 3 == k || (n + 1) % 3 == k)
                .map(|&n| n * 10)
                .collect();
            assert_eq!(list(k as usize), &want[..], "bucket {k}");
        }
        assert!(list(3).is_empty());
        let (start, entries) = packed(2, &[] as &[u32], |&n| n, |_, put| put(0));
        assert_eq!((start, entries), (vec![0, 0, 0], vec![]));
    }
}
