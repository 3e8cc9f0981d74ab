//! A peer program run with a time limit. A test that waits on a peer (a browser, a Python
//! tool) must not wait for ever: CI has a hard limit for the whole run, and one stuck peer
//! (a CI run hung for 80 minutes on a browser test under the loopback check's tracer) would
//! spend it all and say nothing. When the limit passes, every process the peer started is
//! described (state, what it waits in, its tracer) and killed, and the caller gets
//! [`Stuck`] with that description and what the peer had printed.

use std::io::Read;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A peer that did not finish within its limit, killed with every process under it.
#[derive(Debug)]
pub struct Stuck {
    /// What the peer had written to stdout and stderr before it was killed.
    pub stdout: String,
    pub stderr: String,
    /// One line per process of the peer's tree at the limit: pid, state, wait channel,
    /// tracer and command line.
    pub processes: String,
}

impl std::fmt::Display for Stuck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "stuck past its limit and killed; its processes then:\n{}\nstdout:\n{}\nstderr:\n{}",
            self.processes, self.stdout, self.stderr
        )
    }
}

/// Runs `cmd` (stdin closed, stdout and stderr captured) and returns its output, or
/// [`Stuck`] once `limit` has passed, with the peer and everything it started killed.
/// Panics only if the program cannot be started at all.
pub fn output(mut cmd: Command, limit: Duration) -> Result<Output, Stuck> {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{cmd:?} cannot start: {e}"));
    // Read both pipes on threads: a peer that fills one pipe while the other is read would
    // block, and so would this wait.
    let drain = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut buf);
            }
            buf
        })
    };
    let out = drain(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let err = drain(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let deadline = Instant::now() + limit;
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break Some(status),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            _ => break None,
        }
    };
    let Some(status) = status else {
        let tree = tree(child.id());
        let processes = tree.iter().map(describe).collect::<Vec<_>>().join("\n");
        // Killed leaves first would let a parent start another; all at once, with SIGKILL.
        // The shell's own `kill`: a machine may have no kill program (procps is not in a
        // minimal Debian).
        let _ = Command::new("sh")
            .args(["-c", "kill -KILL \"$@\" 2>/dev/null", "sh"])
            .args(tree.iter().map(u32::to_string))
            .status();
        let _ = child.wait();
        let text = |h: std::thread::JoinHandle<Vec<u8>>| {
            String::from_utf8_lossy(&h.join().unwrap_or_default()).into_owned()
        };
        return Err(Stuck {
            stdout: text(out),
            stderr: text(err),
            processes,
        });
    };
    Ok(Output {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
    })
}

/// `root` and every process descended from it, read from /proc. A browser puts its own
/// processes in a session of their own, so the process group would miss them; parents do not.
fn tree(root: u32) -> Vec<u32> {
    let parents: Vec<(u32, u32)> = std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter_map(|pid| Some((pid, stat(pid)?.1)))
        .collect();
    let mut found = vec![root];
    let mut i = 0;
    while i < found.len() {
        let p = found[i];
        found.extend(parents.iter().filter(|(_, pp)| *pp == p).map(|(c, _)| *c));
        i += 1;
    }
    found
}

/// The state letter and parent of `pid` from /proc/PID/stat (the command name, in
/// parentheses, may hold spaces and parentheses, so the fields are read after the last ')').
fn stat(pid: u32) -> Option<(char, u32)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let mut rest = s.rsplit_once(')')?.1.split_whitespace();
    let state = rest.next()?.chars().next()?;
    let ppid = rest.next()?.parse().ok()?;
    Some((state, ppid))
}

/// One line saying what `pid` was doing: its state (T: stopped, t: stopped by its tracer),
/// the kernel function it waits in, its tracer and its command line.
fn describe(pid: &u32) -> String {
    let read = |f: &str| std::fs::read_to_string(format!("/proc/{pid}/{f}")).unwrap_or_default();
    let state = stat(*pid).map_or('?', |s| s.0);
    let tracer = read("status")
        .lines()
        .find_map(|l| l.strip_prefix("TracerPid:"))
        .map(str::trim)
        .unwrap_or("?")
        .to_string();
    let cmd: String = read("cmdline")
        .replace('\0', " ")
        .chars()
        .take(160)
        .collect();
    format!(
        "  {pid} state {state} wchan {} tracer {tracer}: {cmd}",
        read("wchan")
    )
}
