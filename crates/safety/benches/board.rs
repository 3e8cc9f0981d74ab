//! Cost of one board frame (all six channels) for one vehicle, and frames per second across
//! 1,000 vehicles. Baseline in the same run: copying the command through unchanged, which is
//! what a vehicle without a board would do.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use safety::{Board, Params, Pulses, Sensors, MOTORS_MAX};
use std::time::Duration;

fn quad() -> Params {
    let classes = Params::parse(include_str!("../../../vehicles/classes.toml")).expect("valid");
    classes["quadrotor"].clone()
}

fn frames(c: &mut Criterion) {
    let p = quad();
    let dt = p.frame_us();
    let mut g = c.benchmark_group("board");
    g.throughput(Throughput::Elements(1));
    let mut hover: Pulses = [0; MOTORS_MAX];
    hover[..4].fill(1500);
    let mut b = Board::new("uav-1", p.clone());
    let mut t = 0u64;
    // Bring the board to hover first (ramping up from cut).
    for _ in 0..200 {
        t += dt;
        b.frame(t, &hover, &Sensors::NOMINAL);
    }
    g.bench_function("frame_pass", |bch| {
        bch.iter(|| {
            t += dt;
            b.frame(t, black_box(&hover), black_box(&Sensors::NOMINAL))
        })
    });
    // The output invariant the board checks on every frame, alone: its share of a frame.
    let (prev, out, step) = (*b.last_output(), hover, p.ramp_step_us());
    g.bench_function("output_invariant_check", |bch| {
        bch.iter(|| p.admits_with_step(black_box(&prev), black_box(&out), step))
    });
    let mut over = hover;
    over[..4].fill(2100);
    let tilted_near = Sensors {
        tilt_deg: 40.0,
        range_m: 2.0,
        ..Sensors::NOMINAL
    };
    g.bench_function("frame_clamping_steady", |bch| {
        bch.iter(|| {
            t += dt;
            b.frame(t, black_box(&over), black_box(&tilted_near))
        })
    });
    let mut wild = hover;
    let mut k = 0u16;
    let tilted = Sensors {
        tilt_deg: 40.0,
        range_m: 2.0,
        ..Sensors::NOMINAL
    };
    // Worst case: the command jumps every frame, so the thrust channel's cause changes and a
    // report goes through the tap on almost every frame.
    g.bench_function("frame_clamping_reporting", |bch| {
        bch.iter(|| {
            t += dt;
            k = k.wrapping_add(97);
            wild[0] = 1000 + k % 1200;
            b.frame(t, black_box(&wild), black_box(&tilted))
        })
    });
    g.bench_function("copy_baseline", |bch| bch.iter(|| *black_box(&hover)));
    g.finish();

    let mut g = c.benchmark_group("fleet");
    let n = 1_000;
    g.throughput(Throughput::Elements(n as u64));
    let mut boards: Vec<Board> = (0..n)
        .map(|i| Board::new(&format!("v{i}"), p.clone()))
        .collect();
    let mut t = 0u64;
    g.bench_function("1000_vehicles_one_frame", |bch| {
        bch.iter(|| {
            t += dt;
            for b in boards.iter_mut() {
                black_box(b.frame(t, &hover, &Sensors::NOMINAL));
            }
            for b in boards.iter_mut() {
                b.drain_tap();
            }
        })
    });
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(2))
}

criterion_group! { name = benches; config = config(); targets = frames }
criterion_main!(benches);
