//! Operators: who may log in, with which role, and their signing keys.
//!
//! The users file (`gswarm users add NAME --role operator --users FILE`, password on
//! standard input) holds argon2id hashes in PHC form, never passwords:
//!
//! ```toml
//! [[user]]
//! name = "lt.rossi"
//! role = "operator"            # may authorise; "viewer" may only look
//! hash = "$argon2id$v=19$m=19456,t=2,p=1$..."
//! ```
//!
//! Each operator signs with their own ed25519 key, kept in the keys directory
//! (`<name>.key`, created on first start, mode 0600) and registered for interception over the
//! sea approaches, so that every authorisation the console issues passes the node's gate like
//! any other and can be checked later against the registry recorded in the store.

use argon2::password_hash::{PasswordHash, PasswordHasher, PasswordVerifier, SaltString};
use argon2::Argon2;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Operator,
    Viewer,
    /// Changes the net (a signed, verified change), decides nothing.
    Engineer,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct User {
    pub name: String,
    pub role: Role,
    pub hash: String,
}

#[derive(Debug, Default, Serialize, Deserialize)]
pub struct Users {
    #[serde(default, rename = "user")]
    pub users: Vec<User>,
    /// A hash of a random password, made when the file is read: what an unknown name is
    /// checked against, so that it costs exactly what a known one does.
    #[serde(skip)]
    dummy: String,
}

#[derive(Debug)]
#[non_exhaustive]
pub enum UsersError {
    /// There is no users file at this path (`gswarm users add` creates one).
    Missing(PathBuf),
    /// The file exists but could not be read or written.
    Io(PathBuf, std::io::Error),
    Malformed(String),
    Hash(String),
}

impl std::fmt::Display for UsersError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            UsersError::Missing(p) => write!(f, "no users file at {}", p.display()),
            UsersError::Io(p, e) => write!(f, "users file {}: {e}", p.display()),
            UsersError::Malformed(e) => write!(f, "users file: {e}"),
            UsersError::Hash(e) => write!(f, "password hash: {e}"),
        }
    }
}

impl std::error::Error for UsersError {}

fn read(path: &Path) -> Result<String, UsersError> {
    // The file holds every operator's hash: a link planted in its place (to a file of the
    // planter's, or to where a write would do harm) is refused, not followed.
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(UsersError::Io(
            path.to_path_buf(),
            std::io::Error::other("is a symbolic link: refusing to follow it"),
        ));
    }
    std::fs::read_to_string(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => UsersError::Missing(path.to_path_buf()),
        _ => UsersError::Io(path.to_path_buf(), e),
    })
}

fn salt() -> Result<SaltString, UsersError> {
    let mut b = [0u8; 16];
    getrandom::getrandom(&mut b).map_err(|e| UsersError::Hash(e.to_string()))?;
    SaltString::encode_b64(&b).map_err(|e| UsersError::Hash(e.to_string()))
}

pub fn hash(password: &str) -> Result<String, UsersError> {
    Ok(Argon2::default()
        .hash_password(password.as_bytes(), &salt()?)
        .map_err(|e| UsersError::Hash(e.to_string()))?
        .to_string())
}

/// A user name: 1 to 64 letters, digits, `.`, `-`, `_` (it names a key file and appears in
/// the record, so nothing a shell, a path or a page would read as syntax).
pub fn valid_name(name: &str) -> Result<(), UsersError> {
    let ok = (1..=64).contains(&name.len())
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '.' || c == '-' || c == '_')
        && !name.starts_with('.');
    if ok {
        Ok(())
    } else {
        Err(UsersError::Malformed(format!(
            "user name `{name}`: 1 to 64 letters, digits, . - _ (not starting with .)"
        )))
    }
}

/// Writes a file only its owner can read, whole or not at all: into a new file beside it
/// (created exclusively, mode 0600, so never through a link planted there), synced, then
/// renamed over the path (which replaces a link rather than writing where it points).
pub fn write_private(path: &Path, text: &str) -> Result<(), UsersError> {
    use std::io::Write;
    let io = |e| UsersError::Io(path.to_path_buf(), e);
    let mut b = [0u8; 8];
    getrandom::getrandom(&mut b).map_err(|e| UsersError::Hash(e.to_string()))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", hex::encode(b)));
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        o.mode(0o600);
    }
    let mut f = o.open(&tmp).map_err(io)?;
    let written = f
        .write_all(text.as_bytes())
        .and_then(|()| f.sync_all())
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    Ok(())
}

impl Users {
    pub fn parse(text: &str) -> Result<Users, UsersError> {
        let mut u: Users =
            toml::from_str(text).map_err(|e| UsersError::Malformed(e.to_string()))?;
        for x in &u.users {
            PasswordHash::new(&x.hash)
                .map_err(|e| UsersError::Malformed(format!("user {}: {e}", x.name)))?;
            valid_name(&x.name)?;
        }
        let mut b = [0u8; 24];
        getrandom::getrandom(&mut b).map_err(|e| UsersError::Hash(e.to_string()))?;
        u.dummy = hash(&hex::encode(b))?;
        Ok(u)
    }

    pub fn load(path: &Path) -> Result<Users, UsersError> {
        Users::parse(&read(path)?)
    }

    /// Adds (or replaces) a user and writes the file.
    pub fn add(path: &Path, name: &str, role: Role, password: &str) -> Result<(), UsersError> {
        // Everything is checked before anything is written: a refused name or password
        // leaves the file as it was.
        valid_name(name)?;
        let mut u = if std::fs::symlink_metadata(path).is_ok() {
            Users::load(path)?
        } else {
            Users::default()
        };
        if password.len() < 8 {
            return Err(UsersError::Hash(
                "a password needs at least 8 characters".into(),
            ));
        }
        u.users.retain(|x| x.name != name);
        u.users.push(User {
            name: name.to_string(),
            role,
            hash: hash(password)?,
        });
        let text = toml::to_string(&u).map_err(|e| UsersError::Malformed(e.to_string()))?;
        Users::parse(&text)?;
        write_private(path, &text)
    }

    /// The user, if the password is theirs. Verification takes the same time for an unknown
    /// name (the dummy hash made when the file was read is checked), so names cannot be
    /// probed by timing. It costs an argon2 run: callers on an async runtime run it off
    /// their workers.
    pub fn check(&self, name: &str, password: &str) -> Option<&User> {
        let user = self.users.iter().find(|u| u.name == name);
        let h = user.map_or(self.dummy.as_str(), |u| u.hash.as_str());
        let ok = PasswordHash::new(h).is_ok_and(|p| {
            Argon2::default()
                .verify_password(password.as_bytes(), &p)
                .is_ok()
        });
        user.filter(|_| ok)
    }
}
