//! What a subject remembers of the reaches it made: the speed per newton the last reach of
//! each task gave, for [`EFFORT_MEMORY`] tasks (the subject module's docs: a movement's cost is
//! learnt for that movement).

/// Reach tasks whose effort a subject remembers.
pub const EFFORT_MEMORY: usize = 8;

/// A reach task as the subject tells tasks apart: start, target [m] and desired duration [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ReachKey([f64; 5]);

impl ReachKey {
    /// The task of a reach from `from` to `to` in `duration_s`. Real-time safe.
    pub(super) fn new(from: [f64; 2], to: [f64; 2], duration_s: f64) -> Self {
        ReachKey([from[0], from[1], to[0], to[1], duration_s])
    }

    /// The same task: targets within 1 mm, desired durations within 1 %.
    fn same(&self, other: &ReachKey) -> bool {
        let (a, b) = (self.0, other.0);
        (0..4).all(|i| (a[i] - b[i]).abs() < 1e-3) && (a[4] / b[4] - 1.0).abs() < 0.01
    }
}

/// The speed per newton [(m/s)/N] the last reaches of up to [`EFFORT_MEMORY`] tasks gave, the
/// newest first.
#[derive(Debug, Clone)]
pub(super) struct EffortMemory {
    entries: [(ReachKey, f64); EFFORT_MEMORY],
    remembered: usize,
}

impl EffortMemory {
    /// Nothing remembered.
    pub(super) fn new() -> Self {
        EffortMemory {
            entries: [(ReachKey([f64::NAN; 5]), 0.0); EFFORT_MEMORY],
            remembered: 0,
        }
    }

    /// The speed per newton the last reach of this task gave, if the subject remembers it.
    ///
    /// Real-time safe.
    pub(super) fn recall(&self, key: &ReachKey) -> Option<f64> {
        self.entries[..self.remembered]
            .iter()
            .find(|(k, _)| k.same(key))
            .map(|(_, v)| *v)
    }

    /// Remember `k` for the task `key`: in its slot, or in place of the oldest.
    ///
    /// Real-time safe.
    pub(super) fn remember(&mut self, key: ReachKey, k: f64) {
        let n = self.remembered;
        let slot = match self.entries[..n].iter().position(|(m, _)| m.same(&key)) {
            Some(i) => i,
            None if n < EFFORT_MEMORY => {
                self.remembered += 1;
                n
            }
            None => EFFORT_MEMORY - 1,
        };
        // the newest first: shift the others down, then write it at the top
        self.entries.copy_within(0..slot, 1);
        self.entries[0] = (key, k);
    }
}
