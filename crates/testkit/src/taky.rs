//! The TAK peers of the CoT tests, started and stopped by the tests themselves: the `taky`
//! server on a free loopback port (plain, or TLS requiring a client certificate), and a
//! `pytak` client that prints every event it receives (`scripts/interop/tak_client.py`).

use std::io::BufRead;
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A free port on 127.0.0.1 (bound once and released: the server binds it next).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The TLS side of a server: its certificate and key, the CA it checks clients against.
#[derive(Clone, Debug)]
pub struct ServerTls {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

#[derive(Debug)]
pub struct Server {
    pub port: u16,
    conf: PathBuf,
    child: Option<Child>,
}

/// Waits until something accepts on `port`; panics after `limit`.
pub fn wait_listening(port: u16, limit: Duration) -> Instant {
    let until = Instant::now() + limit;
    loop {
        if TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Instant::now();
        }
        assert!(Instant::now() < until, "nothing listens on {port}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

impl Server {
    /// Writes a taky configuration under `dir` (bound to 127.0.0.1 only) and starts it.
    pub fn start(dir: &Path, tls: Option<&ServerTls>) -> Server {
        let port = free_port();
        let ssl = match tls {
            None => "enabled=false\n".to_string(),
            Some(t) => format!(
                "enabled=true\nclient_cert_required=true\ncert={}\nkey={}\nca={}\n",
                t.cert.display(),
                t.key.display(),
                t.ca.display()
            ),
        };
        let conf = dir.join("taky.conf");
        std::fs::create_dir_all(dir.join("dp")).expect("dir");
        std::fs::write(
            &conf,
            format!(
                "[taky]\nhostname=localhost\nnode_id=TAKY\nbind_ip=127.0.0.1\nredis=false\n\n[cot_server]\nport={port}\nlog_cot=\n\n[dp_server]\nupload_path={}\n\n[ssl]\n{ssl}",
                dir.join("dp").display()
            ),
        )
        .expect("taky.conf");
        let mut s = Server {
            port,
            conf,
            child: None,
        };
        s.up();
        s
    }

    /// Starts the server process and waits until it accepts; returns when it did.
    pub fn up(&mut self) -> Instant {
        let py = crate::tak_python();
        let taky = py.with_file_name("taky");
        let child = Command::new(taky)
            .arg("-c")
            .arg(&self.conf)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("taky starts");
        self.child = Some(child);
        wait_listening(self.port, Duration::from_secs(30))
    }

    /// Kills the server process (as a crash or a restart would).
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A pytak client; its lines arrive on `lines`.
#[derive(Debug)]
pub struct Client {
    child: Child,
    pub lines: mpsc::Receiver<String>,
}

impl Client {
    /// Connects to `url` (with the CA, certificate and key for `tls://`).
    pub fn start(url: &str, tls: Option<[&Path; 3]>) -> Client {
        let py = crate::tak_python();
        let mut cmd = Command::new(py);
        cmd.arg(crate::root().join("scripts/interop/tak_client.py"))
            .arg(url);
        if let Some(files) = tls {
            cmd.args(files);
        }
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("the pytak client starts");
        let out = child.stdout.take().expect("stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in std::io::BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    return;
                }
            }
        });
        Client { child, lines }
    }
}

impl Drop for Client {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// East/north/up positions of the site at `origin` (lat, lon, alt) in WGS84, by pymap3d.
pub fn geodetic(origin: [f64; 3], enu: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let mut child = Command::new(crate::tak_python())
        .arg(crate::root().join("scripts/interop/tak_geodetic.py"))
        .args(origin.map(|x| x.to_string()))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python runs");
    let input = format!(
        "[{}]",
        enu.iter()
            .map(|p| format!("[{},{},{}]", p[0], p[1], p[2]))
            .collect::<Vec<_>>()
            .join(",")
    );
    if let Some(mut i) = child.stdin.take() {
        std::io::Write::write_all(&mut i, input.as_bytes()).expect("stdin");
    }
    let out = child.wait_with_output().expect("output");
    let text = String::from_utf8_lossy(&out.stdout);
    text.trim()
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split("], [")
        .map(|p| {
            let v: Vec<f64> = p
                .trim_matches(|c| c == '[' || c == ']')
                .split(',')
                .map(|x| x.trim().parse().expect("a number"))
                .collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

/// The CA, server, node and client certificates (`scripts/interop/tak_certs.py`) in `dir`.
pub fn certificates(dir: &Path) {
    let ok = Command::new(crate::tak_python())
        .arg(crate::root().join("scripts/interop/tak_certs.py"))
        .arg(dir)
        .status()
        .expect("python runs");
    assert!(ok.success(), "tak_certs.py failed");
}
