//! The socket edge's one way in: every datagram this crate reads goes through [`Ingress`].
//! An ingress knows the senders it expects (configured addresses; here, the loopback
//! socket of the far end it talks to) and refuses and counts any other, so a local process
//! that writes to the port cannot put reports in front of the node; it reads datagrams one by
//! one with `recv_from` until the one it waits for, so queued or injected datagrams never
//! stand in for it. Sockets bind to 127.0.0.1 only.

use serde::Serialize;
use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// The largest UDP payload: a datagram is never cut short by our buffer.
const MAX_DATAGRAM: usize = 65_536;
/// Datagrams a drain takes at most (a full default socket buffer of small datagrams).
const DRAIN_MAX: usize = 4096;
/// Distinct refused senders listed by address; beyond this they are only counted (a flood
/// from many ports must not grow memory without bound).
const LISTED_SENDERS: usize = 64;

/// How long an exchange waits for its datagram before it counts as lost.
pub const TIMEOUT: Duration = Duration::from_secs(2);

/// A socket on 127.0.0.1 with an ephemeral port and a read timeout.
pub fn bind() -> std::io::Result<UdpSocket> {
    let s = UdpSocket::bind("127.0.0.1:0")?;
    s.set_read_timeout(Some(TIMEOUT))?;
    Ok(s)
}

/// Datagrams refused because of who sent them.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Refusals {
    pub datagrams: u32,
    pub bytes: usize,
    /// Refused datagrams per sender (the first [`LISTED_SENDERS`] senders).
    pub senders: BTreeMap<String, u32>,
    /// Refusals not yet reported, per sender: `(datagrams, bytes)` (drained by
    /// [`Refusals::take_new`]); senders beyond [`LISTED_SENDERS`] are summed under `None`.
    #[serde(skip)]
    fresh: BTreeMap<Option<SocketAddr>, (u32, usize)>,
}

impl Refusals {
    fn refuse(&mut self, from: SocketAddr, n: usize) {
        self.datagrams = self.datagrams.saturating_add(1);
        self.bytes = self.bytes.saturating_add(n);
        let key = from.to_string();
        if let Some(c) = self.senders.get_mut(&key) {
            *c = c.saturating_add(1);
        } else if self.senders.len() < LISTED_SENDERS {
            self.senders.insert(key, 1);
        }
        let slot = if self.fresh.contains_key(&Some(from)) || self.fresh.len() < LISTED_SENDERS {
            Some(from)
        } else {
            None
        };
        let e = self.fresh.entry(slot).or_default();
        e.0 = e.0.saturating_add(1);
        e.1 = e.1.saturating_add(n);
    }

    /// The refusals since the last call, one line per sender: a flood is a count in one
    /// line, not a line per datagram (a stranger cannot fill the record at will).
    pub fn take_new(&mut self, feed: &str) -> Vec<String> {
        std::mem::take(&mut self.fresh)
            .into_iter()
            .map(|(from, (k, n))| {
                let who = from.map_or_else(|| "other senders".to_string(), |a| a.to_string());
                let what = if k == 1 {
                    format!("a {n}-byte datagram")
                } else {
                    format!("{k} datagrams ({n} bytes)")
                };
                format!("{feed}: {what} from {who} refused: not a configured sender")
            })
            .collect()
    }
}

/// One receiving socket and the senders it accepts.
#[derive(Debug)]
pub struct Ingress {
    sock: UdpSocket,
    senders: Vec<SocketAddr>,
    pub refused: Refusals,
}

impl Ingress {
    /// A socket on 127.0.0.1 that accepts datagrams from `senders` only.
    pub fn new(senders: Vec<SocketAddr>) -> std::io::Result<Ingress> {
        Ok(Ingress {
            sock: bind()?,
            senders,
            refused: Refusals::default(),
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.sock.local_addr()
    }

    /// Sends from this socket (a link's end both sends and receives on one port, and its
    /// peer expects it from there).
    pub fn send_to(&self, bytes: &[u8], to: SocketAddr) -> std::io::Result<usize> {
        self.sock.send_to(bytes, to)
    }

    /// Adds an expected sender.
    pub fn accept(&mut self, sender: SocketAddr) {
        if !self.senders.contains(&sender) {
            self.senders.push(sender);
        }
    }

    /// Refuses everything already waiting on the socket, before an exchange: nothing sent
    /// before we asked is an answer, and a buffer a stranger has filled has room again for
    /// the datagram we wait for.
    /// At most [`DRAIN_MAX`] datagrams are taken: a flood faster than we read cannot hold
    /// the exchange here (what is left is refused by [`Ingress::next_from`], whose wait is
    /// bounded).
    pub fn drain(&mut self) -> std::io::Result<()> {
        self.sock.set_nonblocking(true)?;
        let mut buf = vec![0u8; MAX_DATAGRAM];
        let mut drained = Ok(());
        for _ in 0..DRAIN_MAX {
            match self.sock.recv_from(&mut buf) {
                Ok((n, from)) => self.refused.refuse(from, n),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => {
                    drained = Err(e);
                    break;
                }
            }
        }
        self.sock.set_nonblocking(false)?;
        drained
    }

    /// The next datagram from `sender` (a lockstep exchange with one peer); every datagram
    /// from anyone else before it, or from an expected sender out of turn, is refused and
    /// counted. The wait is bounded by [`TIMEOUT`] however many datagrams arrive meanwhile,
    /// so a flood costs at most a lost datagram (counted by the caller), never a hang.
    pub fn next_from(&mut self, sender: SocketAddr) -> std::io::Result<Vec<u8>> {
        let deadline = Instant::now() + TIMEOUT;
        let mut buf = vec![0u8; MAX_DATAGRAM];
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    "no datagram from the expected sender in time",
                ));
            }
            self.sock.set_read_timeout(Some(left))?;
            let (n, from) = self.sock.recv_from(&mut buf)?;
            if from == sender && self.senders.contains(&from) {
                buf.truncate(n);
                return Ok(buf);
            }
            self.refused.refuse(from, n);
        }
    }

    /// The next datagram from any expected sender within `wait`, or `None` (a link served
    /// continuously rather than in lockstep); strangers meanwhile are refused and counted.
    pub fn poll(&mut self, wait: Duration) -> std::io::Result<Option<(Vec<u8>, SocketAddr)>> {
        let deadline = Instant::now() + wait;
        let mut buf = vec![0u8; MAX_DATAGRAM];
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.sock.set_read_timeout(Some(left))?;
            match self.sock.recv_from(&mut buf) {
                Ok((n, from)) if self.senders.contains(&from) => {
                    buf.truncate(n);
                    return Ok(Some((buf, from)));
                }
                Ok((n, from)) => self.refused.refuse(from, n),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return Ok(None)
                }
                Err(e) => return Err(e),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flood from one sender between two reports is one line with its count; senders past
    /// the listed ones are summed, so the lines per report stay bounded.
    #[test]
    fn refusals_are_reported_one_line_per_sender_with_their_count() {
        let mut r = Refusals::default();
        let a: SocketAddr = "127.0.0.1:4000".parse().expect("addr");
        for _ in 0..100 {
            r.refuse(a, 10);
        }
        let b: SocketAddr = "127.0.0.1:4001".parse().expect("addr");
        r.refuse(b, 7);
        let lines = r.take_new("radar feed");
        assert_eq!(
            lines,
            vec![
                "radar feed: 100 datagrams (1000 bytes) from 127.0.0.1:4000 refused: not a configured sender",
                "radar feed: a 7-byte datagram from 127.0.0.1:4001 refused: not a configured sender",
            ]
        );
        assert!(r.take_new("radar feed").is_empty(), "said once");
        for port in 0..1000u16 {
            r.refuse(SocketAddr::from(([127, 0, 0, 1], 5000 + port)), 1);
        }
        let lines = r.take_new("radar feed");
        assert_eq!(lines.len(), LISTED_SENDERS + 1);
        assert!(
            lines[0].contains("936 datagrams (936 bytes) from other senders"),
            "{}",
            lines[0]
        );
        assert_eq!((r.datagrams, r.senders.len()), (1101, LISTED_SENDERS));
    }
}
