//! Files named on the command line: what each is, and, when one is missing, which command
//! or shipped file makes it.
//!
//! A newcomer's first error is usually a file that is not there yet; "No such file or
//! directory" alone leaves them to guess what the file is and how to get one (issue 24). Every
//! file the binary reads goes through [`read`], and every store or users file it opens is
//! first checked by [`existing`], so each missing file names its path and its fix. The fixes
//! name `gswarm` commands, which only this crate knows.

use anyhow::{bail, Context, Result};
use std::path::Path;

/// What a file on the command line is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    Net,
    Events,
    Registry,
    Key,
    Policy,
    Fleet,
    Space,
    Store,
    Users,
    NodeConfig,
    Delegation,
    Checkpoints,
}

impl FileKind {
    /// The largest file of this kind read: a feed may be long (a recorded day of reports),
    /// every other kind is a few kilobytes written by hand.
    fn size_max(self) -> u64 {
        match self {
            FileKind::Events => 4 << 30,
            _ => 64 << 20,
        }
    }

    fn what(self) -> &'static str {
        match self {
            FileKind::Net => "net file",
            FileKind::Events => "input-event file",
            FileKind::Registry => "key registry",
            FileKind::Key => "key file",
            FileKind::Policy => "supervisor policy file",
            FileKind::Fleet => "fleet file",
            FileKind::Space => "input space",
            FileKind::Store => "store",
            FileKind::Users => "users file",
            FileKind::NodeConfig => "node configuration",
            FileKind::Delegation => "standing delegation",
            FileKind::Checkpoints => "checkpoint file",
        }
    }

    /// How a user gets a file of this kind at `path`.
    fn fix(self, path: &Path) -> String {
        let p = path.display();
        match self {
            FileKind::Net => {
                "the shipped nets are in nets/ (nets/coastal.toml); the format is docs/net-format.md"
                    .into()
            }
            FileKind::Events => format!(
                "write one JSON object per line ({{\"at\": 10.0, \"token\": {{...}}}}, docs/net-format.md), \
                 or see one with `gswarm run --scenario nominal --json`; `{p}` is read, never created"
            ),
            FileKind::Registry => format!(
                "make a key with `gswarm keys new --id ID --holder operator/NAME --out NAME.key`, and put \
                 the registry entry it prints into {p} (keys/registry.toml is the repository's)"
            ),
            FileKind::Key => format!(
                "make it with `gswarm keys new --id ID --holder operator/NAME --out {p}`, then add the \
                 entry it prints to the key registry"
            ),
            FileKind::Policy => {
                "the shipped policy is policies/coastal.toml (docs/agents.md); without --policy it is built in"
                    .into()
            }
            FileKind::Fleet => {
                "the shipped fleet is vehicles/fleet.toml; without --fleet it is built in".into()
            }
            FileKind::Space => {
                "the shipped input space is verify/coastal.toml (docs/verify.md)".into()
            }
            FileKind::Store => format!(
                "record one with `gswarm run --db {p}` (or `gswarm node --db {p} --events FILE`)"
            ),
            FileKind::Users => format!(
                "create it with `gswarm users add NAME --role operator --users {p}` (the password is \
                 read from standard input)"
            ),
            FileKind::NodeConfig => {
                "scripts/deployment writes a deployment's configurations; the format is docs/mesh.md"
                    .into()
            }
            FileKind::Delegation => format!(
                "a person whose key may delegate signs one with `gswarm auth delegate --key ME.key \
                 --to KEY_ID --mission-type intercept --valid-from UTC --valid-until UTC \
                 --deployment ID --epoch UTC --reason WHY --nonce N --out {p}`"
            ),
            FileKind::Checkpoints => format!(
                "a node writes one with `gswarm node --checkpoints {p}`; `gswarm audit checkpoint \
                 STORE >> {p}` adds a line"
            ),
        }
    }

    /// The error for a missing file of this kind.
    pub fn missing(self, path: &Path) -> anyhow::Error {
        anyhow::anyhow!(
            "no {} at {}: {}",
            self.what(),
            path.display(),
            self.fix(path)
        )
    }
}

/// Reads a file named on the command line.
pub fn read(path: &Path, kind: FileKind) -> Result<String> {
    let limit = kind.size_max();
    let bytes = bounded(path, limit);
    let read = match bytes {
        Ok(b) if b.len() as u64 > limit => {
            bail!(
                "the {} {} is larger than {} MiB: not one (a file without an end, like /dev/zero, took the machine's memory)",
                kind.what(),
                path.display(),
                limit >> 20
            )
        }
        // A feed is read line by line: one line that is not UTF-8 is that line's error (the
        // engine records it and goes on), not the whole feed's.
        Ok(b) if kind == FileKind::Events => Ok(netspec::text_from_bytes(&b)),
        Ok(b) => String::from_utf8(b)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e)),
        Err(e) => Err(e),
    };
    match read {
        Ok(t) => Ok(t),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(kind.missing(path)),
        Err(e) => {
            Err(e).with_context(|| format!("cannot read the {} {}", kind.what(), path.display()))
        }
    }
}

/// At most `limit + 1` bytes of the file at `path` (a pipe is read as it comes: a net may be
/// given as `<(command)`); one byte more than the limit says the file is too large.
fn bounded(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut b = Vec::new();
    std::fs::File::open(path)?
        .take(limit + 1)
        .read_to_end(&mut b)?;
    Ok(b)
}

/// Refuses a path that does not exist, naming how to make it. For files a library opens
/// itself (stores, users), so that their first error is this one.
pub fn existing(path: &Path, kind: FileKind) -> Result<()> {
    if !path.exists() {
        return Err(kind.missing(path));
    }
    if path.is_dir() {
        bail!("{} is a directory, not a {}", path.display(), kind.what());
    }
    Ok(())
}

/// The signing key in the key file at `path`: every command that takes a key file reads it
/// here.
pub fn key(path: &Path) -> Result<authority::Key> {
    authority::Key::from_file(&read(path, FileKind::Key)?)
        .map_err(|e| anyhow::anyhow!("{}: {e:?}", path.display()))
}

/// The key registry file at `path`, its text and parsed, every problem named.
pub fn registry(path: &Path) -> Result<(String, authority::Registry)> {
    let text = read(path, FileKind::Registry)?;
    let registry = authority::Registry::parse(&path.display().to_string(), &text)
        .map_err(|e| anyhow::anyhow!("{}", e.join("\n")))?;
    Ok((text, registry))
}
