//! A newcomer's first hour (issue 24): commands end quietly when their reader goes away, and
//! every first error names the path and the command or file that fixes it.

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gswarm-newcomer-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// How the reader treats the command's standard output.
#[derive(Clone, Copy, Debug)]
enum Reader {
    /// Reads one line, then closes (`| head -1`).
    OneLine,
    /// Closes before the command writes anything: its first write fails, whatever the
    /// output's size (a reader of one line may finish only after a short output was written).
    Closed,
}

/// Runs `gswarm args` in `dir` under `reader`; returns its exit code and standard error.
fn piped(dir: &Path, args: &[&str], reader: Reader) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_gswarm"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("gswarm starts");
    let stdout = child.stdout.take().expect("stdout piped");
    match reader {
        Reader::OneLine => {
            let mut line = String::new();
            std::io::BufReader::new(stdout)
                .read_line(&mut line)
                .expect("one line");
            assert!(!line.is_empty(), "{args:?} printed nothing");
        }
        Reader::Closed => drop(stdout),
    }
    let out = child.wait_with_output().expect("gswarm ends");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn gswarm_in(dir: &Path, args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gswarm"))
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .expect("gswarm runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn every_command_ends_quietly_when_its_reader_closes() {
    let dir = scratch("pipe");
    let (ok, _, err) = gswarm_in(
        &dir,
        &["run", "--scenario", "compromised-worker", "--db", "cw.db"],
    );
    assert!(ok, "{err}");
    let net = root().join("nets/coastal.toml");
    let space = root().join("verify/coastal.toml");
    let (net, space) = (net.to_str().expect("utf8"), space.to_str().expect("utf8"));
    let commands: [&[&str]; 7] = [
        &["run"],
        &["run", "--scenario", "swarm", "--json"],
        &["explain", "cw.db", "M-trk-17-9"],
        &["explain", "cw.db", "M-trk-17-9", "--json"],
        &["verify", net, "--inputs", space],
        &["net", "dot", net],
        &["scenarios"],
    ];
    for args in commands {
        for reader in [Reader::OneLine, Reader::Closed] {
            let (code, err) = piped(&dir, args, reader);
            assert!(
                !err.contains("panicked") && !err.contains("Broken pipe"),
                "{args:?} under {reader:?}: {err}"
            );
            assert_eq!(code, Some(0), "{args:?} under {reader:?}: {err}");
        }
    }
}

/// Asserts that `args` fails in `dir` and that its error contains each of `needles`.
fn fails_saying(dir: &Path, args: &[&str], needles: &[&str]) {
    let (ok, _, err) = gswarm_in(dir, args);
    assert!(!ok, "{args:?} succeeded");
    for n in needles {
        assert!(err.contains(n), "{args:?}: {n:?} not in: {err}");
    }
    assert!(!err.contains("panicked"), "{args:?}: {err}");
}

#[test]
fn a_missing_file_names_its_path_and_the_command_that_makes_it() {
    let dir = scratch("missing");
    // The users file: `serve` in a folder without one.
    fails_saying(
        &dir,
        &["serve", "--db", "x.db"],
        &[
            "no users file at console-users.toml",
            "gswarm users add NAME --role operator --users console-users.toml",
        ],
    );
    assert!(
        !dir.join("x.db").exists(),
        "serve created a store before refusing"
    );
    // The key registry.
    fails_saying(
        &dir,
        &["run", "--registry", "reg.toml"],
        &["no key registry at reg.toml", "gswarm keys new"],
    );
    // A key file.
    fails_saying(
        &dir,
        &[
            "auth",
            "sign",
            "--key",
            "me.key",
            "--at",
            "25",
            "--subject",
            "9",
            "--events",
            "e.jsonl",
            "--reason",
            "ROE",
        ],
        &[
            "no key file at me.key",
            "gswarm keys new --id ID --holder operator/NAME --out me.key",
        ],
    );
    // A store, for every command that reads one.
    for args in [
        &["audit", "verify", "gone.db"][..],
        &["audit", "head", "gone.db"],
        &["replay", "gone.db"],
        &["explain", "gone.db", "M-1"],
    ] {
        fails_saying(
            &dir,
            args,
            &["no store at gone.db", "gswarm run --db gone.db"],
        );
        assert!(
            !dir.join("gone.db").exists(),
            "{args:?} created the store it was asked to read"
        );
    }
    // A net and an input space.
    fails_saying(
        &dir,
        &["net", "check", "my.toml"],
        &["no net file at my.toml", "nets/coastal.toml"],
    );
    fails_saying(
        &dir,
        &["verify", "my.toml", "--inputs", "space.toml"],
        &["no net file at my.toml"],
    );
}

#[test]
fn nonsensical_arguments_are_refused_with_the_valid_range() {
    let dir = scratch("args");
    let sign = |extra: &[&'static str]| -> Vec<&'static str> {
        let mut v = vec![
            "auth",
            "sign",
            "--key",
            "k",
            "--subject",
            "9",
            "--events",
            "e.jsonl",
            "--reason",
            "r",
        ];
        v.extend_from_slice(extra);
        v
    };
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["sim", "--runs", "0"], "0 is not in 1..=100000"),
        (vec!["sim", "--threads", "0"], "0 is not in 1..=1024"),
        (sign(&["--at", "-1"]), "0 or more"),
        (sign(&["--at", "1", "--ttl-s", "0"]), "more than 0"),
        (sign(&["--at", "1", "--ttl-s", "inf"]), "more than 0"),
        (sign(&["--at", "1", "--decision", "yes"]), "approve, deny"),
        (vec!["serve", "--speed", "0"], "0.01 to 1000"),
        (vec!["serve", "--speed", "NaN"], "0.01 to 1000"),
        (vec!["bench", "scale", "--max", "50"], "10, 100, 1000"),
        (vec!["bench", "scale", "--targets", "0"], "1..=1000"),
        (vec!["bench", "scale", "--bus", "dds"], "local, zenoh"),
        (
            vec![
                "verify",
                "n.toml",
                "--inputs",
                "s.toml",
                "--states-max",
                "0",
            ],
            "0 is not in 1..",
        ),
        (vec!["run", "--strategy", "best"], "tb-cspn, opportunistic"),
        (vec!["run", "--supervisor", "me"], "human, delegated"),
        (
            vec!["users", "add", "x", "--role", "admin"],
            "operator, viewer",
        ),
    ];
    for (args, needle) in cases {
        fails_saying(&dir, &args, &[needle]);
    }
    assert!(!dir.join("sim-report").exists(), "--runs 0 wrote a report");
}

/// Outside review: `gswarm serve` with its default key window could not be started again on
/// its own store (the window moved with the start time, so the registry "changed"). The key
/// directory keeps the window it chose; the second start resumes.
#[test]
fn a_console_started_again_on_its_own_store_resumes() {
    let dir = scratch("serve-again");
    let mut add = Command::new(env!("CARGO_BIN_EXE_gswarm"))
        .args([
            "users", "add", "op", "--role", "operator", "--users", "u.toml",
        ])
        .current_dir(&dir)
        .stdin(Stdio::piped())
        .spawn()
        .expect("gswarm users add");
    {
        use std::io::Write;
        let mut stdin = add.stdin.take().expect("stdin");
        stdin
            .write_all(b"correct horse battery staple 42\n")
            .expect("password");
    }
    assert!(add.wait().expect("ends").success());
    for start in 1..=2 {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gswarm"))
            .args([
                "serve",
                "--db",
                "c.db",
                "--users",
                "u.toml",
                "--listen",
                "127.0.0.1:0",
            ])
            .current_dir(&dir)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("gswarm serve");
        let mut line = String::new();
        std::io::BufReader::new(child.stdout.take().expect("stdout"))
            .read_line(&mut line)
            .expect("a line");
        let _ = child.kill();
        let out = child.wait_with_output().expect("ends");
        assert!(
            line.starts_with("console on http://127.0.0.1:"),
            "start {start}: {line:?}, stderr {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert!(dir.join("c.db.keys/key-window").exists());
}
