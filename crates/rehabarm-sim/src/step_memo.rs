//! [`StepMemo`]: what depends on the time step alone, remembered per exact step (the subject's
//! noise and tremor, the simulated robot's lag).

/// Slots of a [`StepMemo`] (a power of two).
const MEMO_SLOTS: usize = 64;

/// What depends on the time step alone (an `exp`, a `sincos`), remembered per exact step.
///
/// A steady clock's steps differ in their last bits (`t_k - t_(k-1)` with `t_k = k dt`: a few
/// dozen distinct values in a day of ticks), so a value cached for the last step only is
/// recomputed nearly every tick. This table keeps one value per step's bit pattern (a hashed
/// slot; a collision recomputes): what it returns is bit for bit what computing it would
/// return, at the cost of a lookup.
#[derive(Debug, Clone)]
pub(crate) struct StepMemo<T: Copy> {
    keys: [u64; MEMO_SLOTS],
    values: [T; MEMO_SLOTS],
}

impl<T: Copy> StepMemo<T> {
    /// An empty table (`fill` only fills the slots; no key matches them).
    pub(crate) fn new(fill: T) -> Self {
        StepMemo {
            keys: [f64::NAN.to_bits(); MEMO_SLOTS],
            values: [fill; MEMO_SLOTS],
        }
    }

    /// `compute(dt)`, from the table when this exact `dt` was seen (a NaN never is).
    ///
    /// Real-time safe.
    pub(crate) fn get(&mut self, dt: f64, compute: impl FnOnce(f64) -> T) -> T {
        let bits = dt.to_bits();
        // Fibonacci hashing: the top bits of the product depend on every bit of the step
        let slot = (bits.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 58) as usize % MEMO_SLOTS;
        if self.keys[slot] == bits && !dt.is_nan() {
            return self.values[slot];
        }
        let value = compute(dt);
        self.keys[slot] = bits;
        self.values[slot] = value;
        value
    }
}
