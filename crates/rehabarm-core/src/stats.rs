//! Tick-period statistics in a preallocated histogram (the loop's report).

const BINS: usize = 20_000; // 1 us bins up to 20 ms

/// Tick-period statistics in a preallocated histogram (no allocation per tick).
#[derive(Debug, Clone)]
pub struct PeriodStats {
    bins: Box<[u32; BINS]>,
    count: u64,
    above: u64,
    overruns: u64,
    max_s: f64,
    nominal_s: f64,
}

impl PeriodStats {
    /// Empty statistics for a nominal period; a period over 1.5 times it is an overrun.
    pub fn new(nominal_s: f64) -> Self {
        PeriodStats {
            bins: Box::new([0; BINS]),
            count: 0,
            above: 0,
            overruns: 0,
            max_s: 0.0,
            nominal_s,
        }
    }

    /// Record one period [s].
    ///
    /// Real-time safe.
    pub fn record(&mut self, period_s: f64) {
        self.count += 1;
        self.max_s = self.max_s.max(period_s);
        if period_s > 1.5 * self.nominal_s {
            self.overruns += 1;
        }
        let bin = (period_s * 1e6).floor();
        if bin >= 0.0 && (bin as usize) < BINS {
            self.bins[bin as usize] += 1;
        } else {
            self.above += 1;
        }
    }

    /// Periods recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Periods over 1.5 times the nominal one.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// The longest period [s].
    pub fn max_s(&self) -> f64 {
        self.max_s
    }

    /// The `q` quantile of the periods (0..1) [s], to the microsecond; NaN when empty.
    pub fn quantile_s(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                return (i as f64 + 0.5) * 1e-6;
            }
        }
        self.max_s
    }
}
