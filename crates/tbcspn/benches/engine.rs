//! Engine benchmarks. Each group runs its baseline in the same process, so the figures are
//! read as ratios (`scripts/bench-report` prints them from criterion's estimates).
//!
//! - `coastal`: observation tokens per second through the shipped coastal net, with its
//!   real CEL guards and output expressions.
//! - `window_join`: one window join against a place holding 10, 1,000 or 100,000 live
//!   tokens, on the engine (ordered index + anchored search) and as a plain linear scan.
//! - `fork_join`: a plain fork/join net without windows, on this engine and on `libpetri`'s
//!   precompiled executor, both without a record (`NoopEventStore`, libpetri's fastest) and
//!   recording its events in memory (`InMemoryEventStore`: like this engine, which always
//!   records every firing).
//! - `invariants`: the firing invariants the engine checks on every firing, in every build
//!   (`Firing::invariant_broken`), over all the firings of the coastal stream, beside
//!   `coastal/observations` (the whole run, checks included): their share of a run.
//! - `fork_join/paired`: the same two engines run alternately, one of ours then one of
//!   libpetri's (no record, then recording), each run timed on its own. A shared VM's speed
//!   drifts by tens of percent within a minute, which separate benchmarks taken one after the
//!   other turn into a drifting ratio; paired runs see the same machine, so the ratio of each
//!   pair is written to `target/criterion/fork_join_paired.json` for `scripts/bench-report`.
//! - `sharded/paired`: two independent sectors' coastal streams, on one core in turn and on
//!   two cores at once, paired the same way (`sharded_paired.json`).

mod workloads;

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use std::cell::RefCell;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tbcspn::*;
use workloads::*;

fn coastal(c: &mut Criterion) {
    let spec = coastal_spec();
    let stream = coastal_stream(2_000);
    let mut g = c.benchmark_group("coastal");
    g.throughput(Throughput::Elements(stream.len() as u64));
    g.bench_function("observations", |b| {
        b.iter_batched(
            || stream.clone(),
            |stream| {
                let engine = run_coastal(&spec, stream);
                assert_eq!(engine.firings(), 2_000 * 5);
                engine
            },
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

fn invariants(c: &mut Criterion) {
    let spec = coastal_spec();
    let stream = coastal_stream(2_000);
    let mut engine = Engine::new(spec.build().expect("builds"), Config::default());
    let mut firings = Vec::new();
    for (at, d) in stream.iter().cloned() {
        let _ = engine.inject(at, d);
        firings.extend(
            engine
                .take_events()
                .into_iter()
                .filter_map(|e| match e.body {
                    EventBody::Fired(f) => Some((e.t, f)),
                    _ => None,
                }),
        );
    }
    assert_eq!(firings.len(), 2_000 * 5);
    let mut g = c.benchmark_group("invariants");
    g.throughput(Throughput::Elements(stream.len() as u64));
    g.bench_function("coastal_checks", |b| {
        b.iter(|| {
            firings
                .iter()
                .filter(|(t, f)| f.invariant_broken(*t).is_some())
                .count()
        })
    });
    g.finish();
}

fn window_join(c: &mut Criterion) {
    let mut g = c.benchmark_group("window_join");
    for n in [10usize, 1_000, 100_000] {
        let mut engine = Engine::new(
            join_net(),
            Config {
                record_not_fired: false,
                ..Config::default()
            },
        );
        for i in 0..n {
            engine
                .inject(
                    Time::ZERO,
                    keyed("a", 0.0, 1000.0 + i as f64 * 0.1, (i % 2) as i64),
                )
                .expect("placed");
        }
        engine.clear_events();
        let place: Vec<Arc<Token>> = engine.tokens_in("a");
        let mut x: u64 = 88172645463325252;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        g.bench_with_input(BenchmarkId::new("engine", n), &n, |bch, &n| {
            bch.iter(|| {
                let i = (next() as usize) % n;
                let d = keyed("b", 0.0, 1000.0 + i as f64 * 0.1, (i % 2) as i64);
                let r = engine.inject(Time::ZERO, d);
                engine.clear_events();
                r
            })
        });
        let probes: Vec<Arc<Token>> = place.iter().step_by((n / 10).max(1)).cloned().collect();
        let ths = Span::from_secs_f64(0.5).expect("finite");
        let mut k = 0usize;
        g.bench_with_input(BenchmarkId::new("linear_scan", n), &n, |bch, _| {
            bch.iter(|| {
                k = (k + 1) % probes.len();
                scan_join(&place, &probes[k], ths).map(|t| t.id())
            })
        });
    }
    g.finish();
}

fn fork_join(c: &mut Criterion) {
    let mut g = c.benchmark_group("fork_join");
    g.throughput(Throughput::Elements((2 * FORK_JOIN_TOKENS) as u64));
    let drafts = fork_join_drafts();
    g.bench_function("tbcspn", |b| {
        b.iter_batched(
            || fork_join_engine(drafts.clone()),
            run_fork_join_ours,
            BatchSize::LargeInput,
        )
    });
    let lp = LibpetriForkJoin::new();
    g.bench_function("libpetri", |b| {
        b.iter_batched(|| lp.marking(), |m| lp.run(m), BatchSize::LargeInput)
    });
    g.bench_function("libpetri_recording", |b| {
        b.iter_batched(
            || lp.marking(),
            |m| lp.run_recording(m),
            BatchSize::LargeInput,
        )
    });
    // (ours, libpetri, libpetri recording) seconds of each round.
    let rounds: RefCell<Vec<[f64; 3]>> = RefCell::new(Vec::new());
    g.bench_function("paired", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let engine = fork_join_engine(drafts.clone());
                let t = Instant::now();
                let engine = run_fork_join_ours(engine);
                let ours = t.elapsed();
                let m = lp.marking();
                let t = Instant::now();
                let ex = lp.run(m);
                let theirs = t.elapsed();
                let m = lp.marking();
                let t = Instant::now();
                let exr = lp.run_recording(m);
                let theirs_rec = t.elapsed();
                // Teardown outside the timed parts, as in the benchmarks above.
                drop((engine, ex, exr));
                rounds.borrow_mut().push([
                    ours.as_secs_f64(),
                    theirs.as_secs_f64(),
                    theirs_rec.as_secs_f64(),
                ]);
                total += ours + theirs + theirs_rec;
            }
            total
        })
    });
    g.finish();
    write_rounds(
        "fork_join_paired.json",
        ["tbcspn_s", "libpetri_s", "libpetri_recording_s"],
        &rounds.borrow(),
    );
}

/// Two independent sectors, each its own engine on its own coastal stream (a node sharding
/// its sectors: the engine stays single-threaded per sector). One core runs both in turn;
/// two cores run one each, the second on a sector thread started once. Paired like
/// fork/join, each round timing both ways, so the ratio of each round is read off the same
/// machine state (`sharded_paired.json`: its columns name what each round holds).
fn sharded(c: &mut Criterion) {
    let spec = coastal_spec();
    let sectors = [coastal_stream(2_000), coastal_stream(2_000)];
    let mut g = c.benchmark_group("sharded");
    g.throughput(Throughput::Elements(
        (sectors[0].len() + sectors[1].len()) as u64,
    ));
    let rounds: RefCell<Vec<[f64; SHARDED_COLUMNS]>> = RefCell::new(Vec::new());
    // The second core is a sector thread started once, as a node's would be, not a thread
    // spawned per round: a fresh thread starts on a cold heap and stack, which a node pays
    // once, not per input. Like a node's sector, it has its own net and its own bridge's
    // interned token heads and names (shared ones would have both cores count references on
    // the same cache lines). Told to go, it runs a copy of its stream, says so with its time
    // on a core, then drops its engine on its own heap and says that too (outside the
    // timing, as in the one-core run).
    // The machine's own ratio, in the same rounds: a pointer chase over a random cycle of
    // 4 MB per core (memory-bound, as the engine's sector is, but touching nothing shared).
    // A second control, compute-bound (`spin`): the two vCPUs of this VM are at times one
    // core's two hardware threads, which halves what high-IPC work gets from the second
    // while a pointer chase barely notices; each round reads the engine's ratio beside both.
    let chases = [chase_cycle(1), chase_cycle(2)];
    let (work_tx, work_rx) = std::sync::mpsc::sync_channel::<Work>(1);
    let (done_tx, done_rx) = std::sync::mpsc::sync_channel::<Option<(f64, f64)>>(2);
    std::thread::scope(|scope| {
        let spec = &spec;
        scope.spawn(move || {
            let own_spec = coastal_spec();
            let own_stream = coastal_stream(2_000);
            let own_chase = chase_cycle(3);
            // The stream is copied when the main thread copies its own, before the clock
            // starts: the copy is not the sector's work, and both start as warm.
            let mut next = Vec::new();
            for work in work_rx {
                match work {
                    Work::Prepare => {
                        next = own_stream.clone();
                        if done_tx.send(None).is_err() {
                            return;
                        }
                        continue;
                    }
                    Work::Chase => {
                        let t = Instant::now();
                        std::hint::black_box(chase(&own_chase));
                        let _ = done_tx.send(Some((t.elapsed().as_secs_f64(), 0.0)));
                        continue;
                    }
                    Work::Spin => {
                        let t = Instant::now();
                        std::hint::black_box(spin(std::hint::black_box(3)));
                        let _ = done_tx.send(Some((t.elapsed().as_secs_f64(), 0.0)));
                        continue;
                    }
                    Work::Sector => {}
                }
                let stream = std::mem::take(&mut next);
                let (before, faults0) = (on_core_s(), faults());
                let engine = run_coastal(&own_spec, stream);
                let spent = (on_core_s() - before, faults() - faults0);
                if done_tx.send(Some(spent)).is_err() {
                    return;
                }
                drop(engine);
                if done_tx.send(None).is_err() {
                    return;
                }
            }
        });
        g.bench_function("paired", |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let (a, z) = (sectors[0].clone(), sectors[1].clone());
                    let (steal0, s0, f0) = (steal_s(), on_core_s(), faults());
                    let t = Instant::now();
                    let ea = run_coastal(spec, a);
                    let ez = run_coastal(spec, z);
                    let one = t.elapsed();
                    let (one_core, one_faults) = (on_core_s() - s0, faults() - f0);
                    let steal_one = steal_s() - steal0;
                    drop((ea, ez));
                    work_tx.send(Work::Prepare).expect("the sector thread runs");
                    done_rx.recv().expect("the sector thread copied its stream");
                    let z = sectors[1].clone();
                    let (steal0, s0, f0) = (steal_s(), on_core_s(), faults());
                    let t = Instant::now();
                    work_tx.send(Work::Sector).expect("the sector thread runs");
                    let ez = run_coastal(spec, z);
                    let (main_core, main_faults) = (on_core_s() - s0, faults() - f0);
                    let (other, other_faults) = done_rx
                        .recv()
                        .ok()
                        .flatten()
                        .expect("the sector thread ran its stream");
                    let two = t.elapsed();
                    let steal_two = steal_s() - steal0;
                    drop(ez);
                    done_rx
                        .recv()
                        .expect("the sector thread dropped its engine");
                    // The control: the same pairing, on the pointer chase.
                    let t = Instant::now();
                    std::hint::black_box((chase(&chases[0]), chase(&chases[1])));
                    let chase_one = t.elapsed();
                    let t = Instant::now();
                    work_tx.send(Work::Chase).expect("the sector thread runs");
                    std::hint::black_box(chase(&chases[1]));
                    done_rx.recv().expect("the sector thread ran its chase");
                    let chase_two = t.elapsed();
                    // The second control: compute-bound, the same pairing.
                    let t = Instant::now();
                    std::hint::black_box((
                        spin(std::hint::black_box(1)),
                        spin(std::hint::black_box(2)),
                    ));
                    let spin_one = t.elapsed();
                    let t = Instant::now();
                    work_tx.send(Work::Spin).expect("the sector thread runs");
                    std::hint::black_box(spin(std::hint::black_box(2)));
                    done_rx.recv().expect("the sector thread ran its spin");
                    let spin_two = t.elapsed();
                    rounds.borrow_mut().push([
                        one.as_secs_f64(),
                        two.as_secs_f64(),
                        one_core,
                        main_core,
                        other,
                        steal_one,
                        steal_two,
                        one_faults,
                        main_faults,
                        other_faults,
                        chase_one.as_secs_f64(),
                        chase_two.as_secs_f64(),
                        spin_one.as_secs_f64(),
                        spin_two.as_secs_f64(),
                    ]);
                    total += one + two;
                }
                total
            })
        });
        // Closing the work channel ends the sector thread, so the scope can end.
        drop(work_tx);
    });
    g.finish();
    write_rounds(
        "sharded_paired.json",
        [
            "one_core_s",
            "two_cores_s",
            "one_core_on_core_s",
            "two_cores_main_on_core_s",
            "two_cores_sector_thread_on_core_s",
            "one_core_stolen_s",
            "two_cores_stolen_s",
            "one_core_page_faults",
            "two_cores_main_page_faults",
            "two_cores_sector_thread_page_faults",
            "chase_one_core_s",
            "chase_two_cores_s",
            "spin_one_core_s",
            "spin_two_cores_s",
        ],
        &rounds.borrow(),
    );
}

const SHARDED_COLUMNS: usize = 14;

/// What the sector thread is told to do.
#[derive(Clone, Copy, Debug)]
enum Work {
    /// Copy the next stream (untimed).
    Prepare,
    Sector,
    Chase,
    Spin,
}

/// Steps of one chase: about as long as one sector's stream on this VM.
const CHASE_STEPS: usize = 250_000;

/// Rounds of the compute-bound control: about as long as one sector's stream on this VM.
const SPIN_ROUNDS: u64 = 15_000_000;

/// The compute-bound control: four independent multiply-xorshift chains in registers, no
/// memory touched, several instructions a cycle (as the engine runs at about three). Work
/// like this slows when the two vCPUs are one core's two hardware threads sharing its
/// execution units; a pointer chase, waiting on memory, barely does.
fn spin(seed: u64) -> u64 {
    let mut x = [seed | 1, seed ^ 0x9E37, seed.rotate_left(17) | 3, !seed];
    for _ in 0..SPIN_ROUNDS {
        for v in &mut x {
            *v = v.wrapping_mul(0x2545_F491_4F6C_DD1D);
            *v ^= *v >> 29;
        }
    }
    x.iter().fold(0, |a, v| a ^ v)
}

/// A random cyclic permutation of 4 MB of indices (Sattolo's algorithm, a fixed seed).
fn chase_cycle(seed: u64) -> Vec<u32> {
    let n = (4 << 20) / 4;
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    for i in (1..n).rev() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        order.swap(i, (x % i as u64) as usize);
    }
    let mut next = vec![0u32; n];
    for i in 0..n {
        next[order[i] as usize] = order[(i + 1) % n];
    }
    next
}

fn chase(next: &[u32]) -> u32 {
    let mut at = 0u32;
    for _ in 0..CHASE_STEPS {
        at = next.get(at as usize).copied().unwrap_or(0);
    }
    at
}

/// The calling thread's time on a core so far, in seconds (`CLOCK_THREAD_CPUTIME_ID`, to
/// the nanosecond; the scheduler's own per-thread account, `/proc/thread-self/schedstat`,
/// moves in 4 ms ticks on this VM, too coarse for a 20 ms round). A thread slowed by what it
/// shares with the other core (memory, the allocator, the kernel's locks) spends more time on
/// its core for the same work; one waiting for the other spends less than the round.
fn on_core_s() -> f64 {
    use nix::time::{clock_gettime, ClockId};
    clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID)
        .map_or(0.0, |t| t.tv_sec() as f64 + t.tv_nsec() as f64 / 1e9)
}

/// The calling thread's minor page faults so far: memory the allocator took from the
/// kernel (again) and touched for the first time.
fn faults() -> f64 {
    use nix::sys::resource::{getrusage, UsageWho};
    getrusage(UsageWho::RUSAGE_THREAD).map_or(0.0, |u| u.minor_page_faults() as f64)
}

/// Seconds of every vCPU's time the hypervisor has stolen since boot (`/proc/stat`, the
/// `steal` column, in clock ticks of 1/100 s): time the guest wanted to run and the host ran
/// something else.
fn steal_s() -> f64 {
    let text = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    text.lines()
        .next()
        .and_then(|cpu| cpu.split_whitespace().nth(8))
        .and_then(|v| v.parse::<f64>().ok())
        .map_or(0.0, |ticks| ticks / 100.0)
}

/// Writes the paired rounds next to criterion's own results (`target/criterion`).
fn write_rounds<const N: usize>(name: &str, columns: [&str; N], rounds: &[[f64; N]]) {
    // A run filtered to other benchmarks times no rounds here: it must not erase the
    // rounds of the last run that did (`-- sharded` emptied fork_join_paired.json).
    if rounds.is_empty() {
        return;
    }
    let Ok(exe) = std::env::current_exe() else {
        return;
    };
    // target/<profile>/deps/engine-<hash>
    let Some(target) = exe.ancestors().nth(3) else {
        return;
    };
    let dir = target.join("criterion");
    let json = serde_json::json!({
        "columns": columns.to_vec(),
        "rounds": rounds.iter().map(|r| r.to_vec()).collect::<Vec<_>>(),
    });
    let _ = std::fs::create_dir_all(&dir);
    if let Err(e) = std::fs::write(dir.join(name), json.to_string()) {
        eprintln!("could not write {name}: {e}");
    }
}
fn config() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
}

criterion_group! { name = benches; config = config(); targets = coastal, window_join, fork_join, invariants, sharded }
criterion_main!(benches);
