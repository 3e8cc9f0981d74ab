//! What the workspace's tests share, once: the workspace root, the interop venv's Python
//! (installed by `scripts/setup-interop` on first use), a script runner whose failure shows
//! the peer's own stderr, peers run under a time limit ([`bounded`]), and the seeded xorshift stream and byte mutator of the small
//! fuzz-style tests, a scratch directory per test, the readers of a recorded store the
//! recovery and crash tests share, and the latency benchmarks' percentiles, result files and
//! plots ([`bench`]). It owns no behaviour of the system; of ours it depends on
//! `store` alone (which depends on nothing of ours), so that any crate's tests but the
//! store's, the engine's included, may use it.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

pub mod bounded;
pub mod taky;

use std::path::PathBuf;
use std::process::Command;

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The interop venv's Python, once `imports` (e.g. `"import asterix, pymavlink"`) succeed in
/// it; runs `scripts/setup-interop` (idempotent, serialised by its own lock) when they do not.
/// The probe's output is captured: pm4py prints a licence banner when imported from `-c`.
/// A net file with the `[[place]]` block named `place` moved to the end: the same net,
/// written in another order (what a net's meaning must not depend on). `None` if the file
/// has no such block followed by another place.
pub fn place_moved_last(net: &str, place: &str) -> Option<String> {
    let start = net.find(&format!("[[place]]\nname = \"{place}\""))?;
    let end = start + net.get(start + 1..)?.find("[[place]]")? + 1;
    Some(format!(
        "{}{}\n{}",
        &net[..start],
        &net[end..],
        &net[start..end]
    ))
}

pub fn python(imports: &str) -> PathBuf {
    venv_python(".interop/venv", imports, "scripts/setup-interop")
}

/// The TAK venv's Python (taky, pytak, pymap3d, cryptography), installed by
/// `scripts/setup-tak` on first use.
pub fn tak_python() -> PathBuf {
    venv_python(
        ".interop/tak-venv",
        "import taky, pytak, pymap3d, cryptography",
        "scripts/setup-tak",
    )
}

/// The Python of the venv at `venv`, once `imports` succeed in it; `setup` (idempotent,
/// serialised by its own lock) runs first when they do not.
fn venv_python(venv: &str, imports: &str, setup: &str) -> PathBuf {
    let py = root().join(venv).join("bin/python");
    let ready = py.exists()
        && Command::new(&py)
            .args(["-c", imports])
            .output()
            .is_ok_and(|o| o.status.success());
    if !ready {
        let ok = Command::new("bash")
            .arg(root().join(setup))
            .status()
            .expect("setup runs");
        assert!(
            ok.success(),
            "{setup} failed: the interop peers are not installed"
        );
    }
    py
}

/// Runs `scripts/interop/<script>` with `args` under the interop Python (with `imports`
/// ready) and returns its stdout; a failing peer fails the test with its own stderr, and a
/// peer still running after five minutes (seconds is the norm) is killed and fails it.
pub fn run_script(imports: &str, script: &str, args: &[&str]) -> Vec<u8> {
    let mut cmd = Command::new(python(imports));
    cmd.arg(root().join("scripts/interop").join(script))
        .args(args);
    let out = bounded::output(cmd, std::time::Duration::from_secs(300))
        .unwrap_or_else(|stuck| panic!("{script}: {stuck}"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// A seeded xorshift64 stream (Marsaglia 2003): the same seed, the same sequence, so a
/// failing case is found again by its round.
#[derive(Clone, Debug)]
pub struct XorShift(u64);

impl XorShift {
    /// A stream from `seed` (0 would stay 0, so it is replaced).
    pub fn new(seed: u64) -> XorShift {
        XorShift(if seed == 0 {
            0x9E37_79B9_7F4A_7C15
        } else {
            seed
        })
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }

    /// A number in `0..n` (`n` > 0).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n.max(1)
    }
}

/// `base` with 1 to `max_edits` random edits: a byte removed, a byte of `junk` inserted, or
/// a byte replaced by one of `junk`.
pub fn mutate(base: &[u8], junk: &[u8], max_edits: u64, rng: &mut XorShift) -> Vec<u8> {
    let mut m = base.to_vec();
    for _ in 0..1 + rng.below(max_edits) {
        if m.is_empty() || junk.is_empty() {
            break;
        }
        let at = rng.below(m.len() as u64) as usize;
        let byte = junk[rng.below(junk.len() as u64) as usize];
        match rng.below(3) {
            0 => {
                m.remove(at);
            }
            1 => m.insert(at, byte),
            _ => m[at] = byte,
        }
    }
    m
}

/// A fresh, empty directory for test `name` of this process, under the system's temp dir.
pub fn scratch(prefix: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("a scratch directory");
    d
}

/// A recorded store read as the recovery and crash tests compare them.
pub mod records {
    use std::path::Path;
    use store::Store;

    /// The bodies of the store's entries of `kind`, in order; panics if it cannot be read.
    pub fn bodies(db: &Path, kind: &str) -> Vec<String> {
        Store::read(db)
            .expect("the store opens")
            .entries(Some(kind))
            .expect("its entries read")
            .into_iter()
            .map(|e| e.body)
            .collect()
    }

    /// How many entries of `kind` (all, for `None`) the store holds; panics if it cannot be
    /// read.
    pub fn count(db: &Path, kind: Option<&str>) -> usize {
        Store::read(db)
            .expect("the store opens")
            .entries(kind)
            .expect("its entries read")
            .len()
    }

    /// [`count`], or 0 when there is no readable store (yet): a process killed before it made
    /// one.
    pub fn count_or_zero(db: &Path, kind: Option<&str>) -> usize {
        Store::read(db).map_or(0, |s| s.entries(kind).map_or(0, |e| e.len()))
    }
}

/// What the latency benchmarks share: percentiles of per-sample timings and the JSON file
/// `scripts/bench-report` reads them from.
pub mod bench {
    /// p50, p99 and p99.9 of `samples` (µs) and their count, as the report reads them.
    pub fn summary(samples: &mut [f64]) -> serde_json::Value {
        samples.sort_by(f64::total_cmp);
        serde_json::json!({
            "p50_us": percentile(samples, 0.5), "p99_us": percentile(samples, 0.99),
            "p999_us": percentile(samples, 0.999), "samples": samples.len(),
        })
    }

    /// The `q` quantile of `sorted` (nearest rank); NaN when there is none.
    pub fn percentile(sorted: &[f64], q: f64) -> f64 {
        if sorted.is_empty() {
            return f64::NAN;
        }
        let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
        sorted[i.min(sorted.len() - 1)]
    }

    /// The distribution of `sorted` latencies (µs) as SVG: the share of samples at or below
    /// each latency, on a log axis, with p50, p99 and p99.9 marked and a goal line, so a
    /// tail reads at a glance (drawn by plotters, as the other reports are).
    pub fn latency_svg(
        title: &str,
        series: &[(&str, &[f64])],
        goal_us: Option<f64>,
    ) -> Result<String, String> {
        use plotters::prelude::*;
        let err = |e: &dyn std::fmt::Display| e.to_string();
        let all = series.iter().flat_map(|(_, v)| v.iter().copied());
        let (lo, hi) = all.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
        if lo > hi {
            return Err("no samples to plot".into());
        }
        let lo = goal_us.map_or(lo, |g| lo.min(g)).max(0.1) * 0.8;
        let hi = hi * 1.25;
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (720, 420)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(&e))?;
            let mut chart = ChartBuilder::on(&root)
                .caption(title, ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(50)
                .build_cartesian_2d((lo..hi).log_scale(), 0.0..1.0)
                .map_err(|e| err(&e))?;
            chart
                .configure_mesh()
                .x_desc("latency (µs, log)")
                .y_desc("share of samples at or below")
                .x_labels(8)
                .x_label_formatter(&|x| format!("{x:.0}"))
                .light_line_style(WHITE)
                .draw()
                .map_err(|e| err(&e))?;
            let colours = [
                RGBColor(0x19, 0x71, 0xc2),
                RGBColor(0xd9, 0x48, 0x0f),
                RGBColor(0x2b, 0x8a, 0x3e),
            ];
            for (k, (name, v)) in series.iter().enumerate() {
                let colour = colours[k % colours.len()];
                let n = v.len().max(1) as f64;
                let line = v.iter().enumerate().map(|(i, x)| (*x, (i + 1) as f64 / n));
                let q = |p: f64| percentile(v, p);
                let label = format!(
                    "{name}: p50 {:.0}, p99 {:.0}, p99.9 {:.0} µs",
                    q(0.5),
                    q(0.99),
                    q(0.999)
                );
                chart
                    .draw_series(LineSeries::new(line, colour.stroke_width(2)))
                    .map_err(|e| err(&e))?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 14, y)], colour.stroke_width(2))
                    });
            }
            if let Some(g) = goal_us {
                chart
                    .draw_series(LineSeries::new(
                        vec![(g, 0.0), (g, 1.0)],
                        BLACK.mix(0.6).stroke_width(1),
                    ))
                    .map_err(|e| err(&e))?
                    .label(format!("goal: p99 ≤ {g} µs"))
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], BLACK));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(|e| err(&e))?;
            root.present().map_err(|e| err(&e))?;
        }
        Ok(svg)
    }

    /// Writes `text` as `name` next to criterion's results (see [`write_json`]).
    pub fn write_text(name: &str, text: &str) {
        let Some(dir) = results_dir() else {
            return;
        };
        if let Err(e) = std::fs::write(dir.join(name), text) {
            eprintln!("could not write {name}: {e}");
        }
    }

    /// `<target>/criterion` of the running benchmark, created.
    fn results_dir() -> Option<std::path::PathBuf> {
        let exe = std::env::current_exe().ok()?;
        let dir = exe.ancestors().nth(3)?.join("criterion");
        let _ = std::fs::create_dir_all(&dir);
        Some(dir)
    }

    /// Writes `v` as `name` next to criterion's results, in the target directory the
    /// running benchmark was built into (`<target>/<profile>/deps/<bench>-<hash>`), so that
    /// `CARGO_TARGET_DIR` is honoured.
    pub fn write_json(name: &str, v: &serde_json::Value) {
        write_text(name, &v.to_string());
    }
}
