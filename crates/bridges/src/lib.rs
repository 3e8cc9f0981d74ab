//! Translation bridges: the only place that knows wire formats.
//!
//! Each bridge is a sans-IO codec — bytes in, typed reports out, and back — with no sockets,
//! threads or clocks; the socket edges are thin and live with the binaries that need them.
//! Decoders never panic and never allocate without bound on any input: every length is
//! checked against the bytes actually there, and every error is a typed value naming what
//! was wrong and where.
//!
//! Today: ASTERIX categories 048 and 062 ([`asterix`]). No Rust crate covers them well (the
//! `asterix` crate is CAT048/034 only and unmaintained), so the codec is ours; it is
//! cross-checked against CroatiaControl's independent `asterix-decoder` (`tests/interop.rs`).

pub mod asterix;
pub mod geo;
pub mod mavlink;
pub mod onvif;
pub mod remoteid;
pub mod reports;
