//! Parameter ramps: new parameters are blended in over a set time, never stepped.

/// A linear ramp of one value from `from` to `to` over `duration_s` (state of the blend).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ramp {
    from: f64,
    to: f64,
    duration_s: f64,
    elapsed_s: f64,
}

impl Ramp {
    /// A ramp that holds `value` (nothing to blend).
    pub fn steady(value: f64) -> Self {
        Ramp {
            from: value,
            to: value,
            duration_s: 0.0,
            elapsed_s: 0.0,
        }
    }

    /// Start blending from the current value to `target` over `duration_s` (0: at once).
    ///
    /// Real-time safe.
    pub fn retarget(&mut self, target: f64, duration_s: f64) {
        self.from = self.value();
        self.to = target;
        self.duration_s = duration_s.max(0.0);
        self.elapsed_s = 0.0;
    }

    /// Advance by `dt_s` and return the new value.
    ///
    /// Real-time safe.
    pub fn advance(&mut self, dt_s: f64) -> f64 {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.elapsed_s = (self.elapsed_s + dt_s).min(self.duration_s);
        }
        self.value()
    }

    /// The current value.
    pub fn value(&self) -> f64 {
        if self.duration_s <= 0.0 || self.elapsed_s >= self.duration_s {
            self.to
        } else {
            self.from + (self.to - self.from) * (self.elapsed_s / self.duration_s)
        }
    }

    /// Whether the blend has reached its target.
    pub fn settled(&self) -> bool {
        self.duration_s <= 0.0 || self.elapsed_s >= self.duration_s
    }

    /// The value being blended to.
    pub fn target(&self) -> f64 {
        self.to
    }
}
