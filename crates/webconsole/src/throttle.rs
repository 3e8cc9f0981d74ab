//! Login throttling: how many wrong passwords an account, and an address, may try before
//! it must wait, and how long.
//!
//! Both are counted, each on its own: an account guessed at from many addresses locks, and
//! one address guessing at many accounts locks. A name that is not an account is counted
//! exactly as one that is, so a lockout (or its absence) says nothing about which names
//! exist. A lock lasts [`Policy::lock`], doubled at each further lock of the same key up to
//! [`Policy::lock_max`]. Every attempt is counted as a failure *before* its password is
//! checked, and refunded if it was right: guesses sent in parallel cannot all be hashed
//! before the count catches up (the outsider of issue 19 got 8 hashed per lock that way).
//! While a key is locked nothing is hashed for it: the guess is refused before argon2 runs,
//! so a guessing loop costs the server a map lookup.
//!
//! It owns only the counting; the clock is passed in (tests move it), and it must not see
//! passwords.

use std::collections::HashMap;
use std::net::IpAddr;
use std::time::{Duration, Instant};

#[derive(Clone, Debug)]
pub struct Policy {
    /// Wrong passwords an account may have before it locks.
    pub per_account: u32,
    /// Wrong passwords one address may send (over all accounts) before it locks.
    pub per_address: u32,
    /// Failures older than this are forgotten.
    pub window: Duration,
    pub lock: Duration,
    pub lock_max: Duration,
}

impl Default for Policy {
    fn default() -> Policy {
        Policy {
            per_account: 5,
            per_address: 20,
            window: Duration::from_secs(15 * 60),
            lock: Duration::from_secs(60),
            lock_max: Duration::from_secs(30 * 60),
        }
    }
}

#[derive(Clone, Debug, Default)]
struct Count {
    failures: Vec<Instant>,
    locked_until: Option<Instant>,
    locks: u32,
}

/// At most this many keys are remembered; beyond, the oldest unlocked are forgotten first
/// (a flood of invented names must not grow the map without bound).
const KEYS_MAX: usize = 100_000;

#[derive(Debug, Default)]
pub struct Throttle {
    policy: Policy,
    accounts: HashMap<String, Count>,
    addresses: HashMap<IpAddr, Count>,
}

/// Why a login attempt is not even tried.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Locked {
    Account { retry_after: Duration },
    Address { retry_after: Duration },
}

impl Locked {
    pub fn retry_after(&self) -> Duration {
        match self {
            Locked::Account { retry_after } | Locked::Address { retry_after } => *retry_after,
        }
    }
}

impl Throttle {
    pub fn new(policy: Policy) -> Throttle {
        Throttle {
            policy,
            ..Throttle::default()
        }
    }

    /// Takes an attempt for `account` from `from`: refused if either is locked, else counted
    /// as a failure until [`Throttle::succeeded`] refunds it.
    pub fn attempt(&mut self, account: &str, from: IpAddr, now: Instant) -> Result<(), Locked> {
        self.check(account, from, now)?;
        self.failed(account, from, now);
        Ok(())
    }

    /// Gives back an attempt's charge that was never checked (the server was too busy).
    pub fn refund(&mut self, account: &str, from: IpAddr) {
        if let Some(c) = self.accounts.get_mut(account) {
            c.failures.pop();
        }
        if let Some(c) = self.addresses.get_mut(&from) {
            c.failures.pop();
        }
    }

    /// Whether an attempt for `account` from `from` may be tried now.
    pub fn check(&self, account: &str, from: IpAddr, now: Instant) -> Result<(), Locked> {
        let left = |c: Option<&Count>| {
            c.and_then(|c| c.locked_until)
                .filter(|u| *u > now)
                .map(|u| u - now)
        };
        if let Some(retry_after) = left(self.addresses.get(&from)) {
            return Err(Locked::Address { retry_after });
        }
        if let Some(retry_after) = left(self.accounts.get(account)) {
            return Err(Locked::Account { retry_after });
        }
        Ok(())
    }

    /// Records a wrong password (or an unknown name: the same).
    pub fn failed(&mut self, account: &str, from: IpAddr, now: Instant) {
        let p = self.policy.clone();
        if self.accounts.len() >= KEYS_MAX {
            forget_some(&mut self.accounts, now);
        }
        if self.addresses.len() >= KEYS_MAX {
            forget_some(&mut self.addresses, now);
        }
        bump(
            self.accounts.entry(account.to_string()).or_default(),
            p.per_account,
            &p,
            now,
        );
        bump(
            self.addresses.entry(from).or_default(),
            p.per_address,
            &p,
            now,
        );
    }

    /// Records a right password: the account's failures are forgotten, and the address's
    /// charge for this attempt is refunded (unless the attempt locked it).
    pub fn succeeded(&mut self, account: &str, from: IpAddr) {
        self.accounts.remove(account);
        if let Some(c) = self.addresses.get_mut(&from) {
            c.failures.pop();
        }
    }
}

fn bump(c: &mut Count, limit: u32, p: &Policy, now: Instant) {
    c.failures.retain(|t| now.duration_since(*t) < p.window);
    c.failures.push(now);
    if c.failures.len() as u32 >= limit {
        let lock = p
            .lock
            .saturating_mul(1u32 << c.locks.min(16))
            .min(p.lock_max);
        c.locked_until = Some(now + lock);
        c.locks += 1;
        c.failures.clear();
    }
}

fn forget_some<K: Clone + Eq + std::hash::Hash>(m: &mut HashMap<K, Count>, now: Instant) {
    m.retain(|_, c| c.locked_until.is_some_and(|u| u > now));
    if m.len() >= KEYS_MAX {
        // Everything is locked: keep the map's bound anyway, forgetting arbitrary keys.
        let drop: Vec<K> = m.keys().take(KEYS_MAX / 10).cloned().collect();
        for k in drop {
            m.remove(&k);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HERE: IpAddr = IpAddr::V4(std::net::Ipv4Addr::LOCALHOST);

    #[test]
    fn an_account_locks_after_its_failures_and_the_lock_doubles() {
        let mut t = Throttle::new(Policy::default());
        let t0 = Instant::now();
        for i in 0..5 {
            assert!(t.check("lt.rossi", HERE, t0).is_ok(), "attempt {i}");
            t.failed("lt.rossi", HERE, t0);
        }
        let Err(Locked::Account { retry_after }) = t.check("lt.rossi", HERE, t0) else {
            panic!("locked");
        };
        assert_eq!(retry_after, Duration::from_secs(60));
        // Another account from the same address is not locked by it (the address has 5 of 20).
        assert!(t.check("watch", HERE, t0).is_ok());
        let t1 = t0 + Duration::from_secs(61);
        assert!(t.check("lt.rossi", HERE, t1).is_ok());
        for _ in 0..5 {
            t.failed("lt.rossi", HERE, t1);
        }
        assert_eq!(
            t.check("lt.rossi", HERE, t1).map_err(|l| l.retry_after()),
            Err(Duration::from_secs(120))
        );
    }

    #[test]
    fn attempts_in_flight_are_counted_before_their_passwords_are_checked() {
        let mut t = Throttle::new(Policy::default());
        let t0 = Instant::now();
        // Eight guesses at once: five are taken, the rest refused before any hashing.
        let taken = (0..8)
            .filter(|_| t.attempt("lt.rossi", HERE, t0).is_ok())
            .count();
        assert_eq!(taken, 5);
    }

    #[test]
    fn an_address_guessing_many_names_locks_and_unknown_names_count_the_same() {
        let mut t = Throttle::new(Policy::default());
        let t0 = Instant::now();
        for i in 0..20 {
            t.failed(&format!("nobody-{i}"), HERE, t0);
        }
        assert!(matches!(
            t.check("lt.rossi", HERE, t0),
            Err(Locked::Address { .. })
        ));
        let elsewhere: IpAddr = "127.0.0.2".parse().expect("ip");
        assert!(t.check("lt.rossi", elsewhere, t0).is_ok());
    }

    #[test]
    fn a_right_password_clears_the_account_and_old_failures_are_forgotten() {
        let mut t = Throttle::new(Policy::default());
        let t0 = Instant::now();
        for _ in 0..4 {
            t.failed("lt.rossi", HERE, t0);
        }
        t.attempt("lt.rossi", HERE, t0).expect("a fifth try");
        t.succeeded("lt.rossi", HERE);
        t.failed("lt.rossi", HERE, t0);
        assert!(t.check("lt.rossi", HERE, t0).is_ok());
        let mut u = Throttle::new(Policy::default());
        for k in 0..4 {
            u.failed("a", HERE, t0 + Duration::from_secs(k));
        }
        // Sixteen minutes later the four are outside the window: one more does not lock.
        u.failed("a", HERE, t0 + Duration::from_secs(16 * 60));
        assert!(u
            .check("a", HERE, t0 + Duration::from_secs(16 * 60))
            .is_ok());
    }
}
