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
    /// Refusals not yet reported as notices (drained by [`Refusals::take_new`]).
    #[serde(skip)]
    fresh: Vec<(SocketAddr, usize)>,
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
        if self.fresh.len() < LISTED_SENDERS {
            self.fresh.push((from, n));
        }
    }

    /// The refusals since the last call, as one line each (at most [`LISTED_SENDERS`] per
    /// call; the rest are in the counts).
    pub fn take_new(&mut self, feed: &str) -> Vec<String> {
        self.fresh
            .drain(..)
            .map(|(from, n)| {
                format!("{feed}: a {n}-byte datagram from {from} refused: not a configured sender")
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
    pub fn drain(&mut self) -> std::io::Result<()> {
        self.sock.set_nonblocking(true)?;
        let mut buf = vec![0u8; MAX_DATAGRAM];
        let drained = loop {
            match self.sock.recv_from(&mut buf) {
                Ok((n, from)) => self.refused.refuse(from, n),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break Ok(()),
                Err(e) => break Err(e),
            }
        };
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
}
