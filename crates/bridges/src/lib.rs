//! Translation bridges: the only place that knows wire formats.
//!
//! Each bridge is a sans-IO codec — bytes in, typed reports out, and back — with no sockets,
//! threads or clocks; the socket edges are thin and live with the binaries that need them.
//! Decoders never panic and never allocate without bound on any input: every length is
//! checked against the bytes actually there, and every error is a typed value naming what
//! was wrong and where.
//!
//! The bridges: ASTERIX CAT034/048/062/065 and whole radar datagrams ([`asterix`]; no Rust
//! crate covers them well, so the codec is ours, cross-checked against CroatiaControl's
//! independent `asterix-decoder` in `tests/interop.rs`), MAVLink messages over `mavlink`
//! ([`mavlink`]), ONVIF analytics metadata ([`onvif`]), ASTM F3411 Remote ID ([`remoteid`]),
//! the RF and acoustic sensors' report lines ([`reports`]), the vehicle links' application
//! layer on MAVLink ([`vehicle`]), Cursor on Target for TAK ([`cot`]), and the site's local
//! frame ([`geo`]).

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

pub mod asterix;
pub mod cot;
pub mod geo;
pub mod mavlink;
pub mod onvif;
pub mod remoteid;
pub mod reports;
pub mod vehicle;
mod xml;
