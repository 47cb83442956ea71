//! What the loop thread pays each tick for the display's latest-value slot: a write of the tick
//! to the triple buffer, beside the telemetry ring's push of the same sample that every tick
//! already makes (its peer; the session layer pops it). Both on this thread, no reader racing.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // benches may panic
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use rehabarm_core::{Latest, TickSample};
use rtrb::RingBuffer;
use triple_buffer::triple_buffer;

fn per_tick(c: &mut Criterion) {
    let sample = TickSample {
        time_s: 1.0,
        output_scale: 1.0,
        ..TickSample::default()
    };
    let (mut input, mut output) = triple_buffer::<Option<Latest>>(&None);
    let mut tick = 0u64;
    c.bench_function("latest_slot_write", |b| {
        b.iter(|| {
            tick += 1;
            input.write(Some(Latest {
                sample: black_box(sample),
                monotonic_ns: tick as i64,
                tick,
            }));
        })
    });
    black_box(output.read());
    let (mut push, mut pop) = RingBuffer::<TickSample>::new(1 << 16);
    c.bench_function("telemetry_ring_push_pop", |b| {
        b.iter(|| {
            push.push(black_box(sample)).unwrap();
            black_box(pop.pop().unwrap());
        })
    });
}

criterion_group!(benches, per_tick);
criterion_main!(benches);
