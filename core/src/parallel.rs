//! Independent items on every core where the `parallel` feature allows (rayon), one after
//! another without it (the web build). Results come back in the items' order.

/// `f` over `items`, stopping at the first error.
pub fn try_map<T: Sync, R: Send, E: Send>(
    items: &[T],
    f: impl Fn(&T) -> Result<R, E> + Sync + Send,
) -> Result<Vec<R>, E> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        items.par_iter().map(f).collect()
    }
    #[cfg(not(feature = "parallel"))]
    items.iter().map(f).collect()
}

/// `f` over `items`.
pub fn map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync + Send) -> Vec<R> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        items.par_iter().map(f).collect()
    }
    #[cfg(not(feature = "parallel"))]
    items.iter().map(f).collect()
}

/// `f` over `items`, each mutably.
pub fn map_mut<T: Send, R: Send>(items: &mut [T], f: impl Fn(&mut T) -> R + Sync + Send) -> Vec<R> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        items.par_iter_mut().map(f).collect()
    }
    #[cfg(not(feature = "parallel"))]
    items.iter_mut().map(f).collect()
}

/// `a` and `b`, at once where there are threads.
pub fn join<A: Send, B: Send>(a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
    #[cfg(feature = "parallel")]
    {
        rayon::join(a, b)
    }
    #[cfg(not(feature = "parallel"))]
    (a(), b())
}

#[cfg(test)]
mod tests {
    #[test]
    fn results_keep_the_items_order_and_the_first_error_stops_the_run() {
        let items: Vec<u32> = (0..100).collect();
        assert_eq!(super::map(&items, |x| x * 2), items.iter().map(|x| x * 2).collect::<Vec<_>>());
        let ok: Result<Vec<u32>, String> = super::try_map(&items, |&x| Ok(x + 1));
        assert_eq!(ok.unwrap()[99], 100);
        let err: Result<Vec<u32>, String> =
            super::try_map(&items, |&x| if x == 50 { Err(format!("item {x}")) } else { Ok(x) });
        assert_eq!(err.unwrap_err(), "item 50");
        let mut items = items;
        assert_eq!(super::map_mut(&mut items, |x| std::mem::replace(x, 0)), (0..100).collect::<Vec<_>>());
        assert!(items.iter().all(|&x| x == 0));
        assert_eq!(super::join(|| 1, || "b"), (1, "b"));
    }
}
