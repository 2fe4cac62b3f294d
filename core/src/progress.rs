//! Progress of a long stage, reported to whoever shows it (a terminal bar in the CLI, nothing
//! in tests). Stages that work on several threads call it from any of them.

/// Where a stage reports how far it is.
pub trait Progress: Sync {
    /// A new step of `total` units begins, named `what`.
    fn begin(&self, what: &str, total: u64);
    /// `n` more units of the current step are done.
    fn advance(&self, n: u64);
    /// The current step is over.
    fn end(&self);
    /// The current step began `done` units in (a resumed run): they count as done. A display
    /// that estimates the time left should leave them out of its rate (the default only
    /// advances by them).
    fn skip(&self, done: u64) {
        self.advance(done);
    }
    /// A short status of the current step beside its progress (a training stage's epoch and
    /// latest losses).
    fn status(&self, _text: &str) {}
}

/// No progress shown.
impl Progress for () {
    fn begin(&self, _what: &str, _total: u64) {}
    fn advance(&self, _n: u64) {}
    fn end(&self) {}
}
