//! The monotonic clock in nanoseconds, and sleeping until an absolute time on it.

#[cfg(unix)]
use nix::{
    errno::Errno,
    sys::time::TimeSpec,
    time::{clock_gettime, clock_nanosleep, ClockId, ClockNanosleepFlags},
};

/// Now [ns]. Real-time safe (a vDSO call).
#[cfg(unix)]
pub fn now_ns() -> i64 {
    clock_gettime(ClockId::CLOCK_MONOTONIC)
        .map(|t| t.tv_sec() * 1_000_000_000 + t.tv_nsec())
        .unwrap_or(0)
}

/// Sleep until `ns` on the monotonic clock (absolute, so no drift accumulates).
#[cfg(unix)]
pub fn sleep_until_ns(ns: i64) {
    let at = TimeSpec::new(ns / 1_000_000_000, ns % 1_000_000_000);
    while let Err(Errno::EINTR) = clock_nanosleep(
        ClockId::CLOCK_MONOTONIC,
        ClockNanosleepFlags::TIMER_ABSTIME,
        &at,
    ) {}
}

#[cfg(not(unix))]
static EPOCH: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();

/// Now [ns].
#[cfg(not(unix))]
pub fn now_ns() -> i64 {
    EPOCH
        .get_or_init(std::time::Instant::now)
        .elapsed()
        .as_nanos() as i64
}

/// Sleep until `ns` (relative sleep: drift is corrected by the next deadline).
#[cfg(not(unix))]
pub fn sleep_until_ns(ns: i64) {
    let rest = ns - now_ns();
    if rest > 0 {
        std::thread::sleep(std::time::Duration::from_nanos(rest as u64));
    }
}
