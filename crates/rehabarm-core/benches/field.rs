//! One field query (obstacle point, distance, force) for both handles on a 1,000-vertex
//! boundary. `bench/bench_field.py` runs this and times the same query done with shapely.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic
#![allow(missing_docs)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use rehabarm_core::{repulsive, FieldParams, Polygon};

fn both_handles(c: &mut Criterion) {
    let left_v = common::star(1000, |i| 0.3 + 0.05 * ((i * 7) as f64).sin());
    let right_v: Vec<[f64; 2]> = left_v.iter().rev().map(|p| [-p[0], p[1]]).collect();
    let left = Polygon::new(&left_v, [0.0, 0.0]).expect("valid");
    let right = Polygon::new(&right_v, [0.0, 0.0]).expect("valid");
    let params = FieldParams::new(530.0, 0.1, 1.0).expect("params");
    let points: Vec<[f64; 2]> = (0..1024)
        .map(|k| {
            let a = k as f64 * 2.399963; // golden angle: spread over all directions
            let r = 0.15 + 0.25 * ((k * 37 % 101) as f64 / 100.0);
            [r * a.cos(), r * a.sin()]
        })
        .collect();
    let mut k = 0usize;
    c.bench_function("field_query_both_handles_1000_vertices", |b| {
        b.iter(|| {
            k = (k + 1) & 1023;
            let p = points[k];
            let l = repulsive(&left, &params, black_box(p));
            let r = repulsive(&right, &params, black_box([-p[0], p[1]]));
            black_box((l, r))
        })
    });
}

criterion_group!(benches, both_handles);
criterion_main!(benches);
