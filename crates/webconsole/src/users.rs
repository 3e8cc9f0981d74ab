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

impl Users {
    pub fn parse(text: &str) -> Result<Users, UsersError> {
        let u: Users = toml::from_str(text).map_err(|e| UsersError::Malformed(e.to_string()))?;
        for x in &u.users {
            PasswordHash::new(&x.hash)
                .map_err(|e| UsersError::Malformed(format!("user {}: {e}", x.name)))?;
            if !x
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '.' || c == '-' || c == '_')
            {
                return Err(UsersError::Malformed(format!(
                    "user name `{}`: letters, digits, . - _ only",
                    x.name
                )));
            }
        }
        Ok(u)
    }

    pub fn load(path: &Path) -> Result<Users, UsersError> {
        Users::parse(&read(path)?)
    }

    /// Adds (or replaces) a user and writes the file.
    pub fn add(path: &Path, name: &str, role: Role, password: &str) -> Result<(), UsersError> {
        let mut u = if path.exists() {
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
        std::fs::write(path, text).map_err(|e| UsersError::Io(path.to_path_buf(), e))?;
        Users::parse(&read(path)?).map(|_| ())
    }

    /// The user, if the password is theirs. Verification takes the same time for an unknown
    /// name (a dummy hash is checked), so names cannot be probed by timing.
    pub fn check(&self, name: &str, password: &str) -> Option<&User> {
        const DUMMY: &str = "$argon2id$v=19$m=19456,t=2,p=1$c29tZXNhbHRzb21lc2FsdA$Q5tFbJ3l0VZ0w8o9b0mJkq1j6l2c5Yf0b1t6Y4m7Qk8";
        let user = self.users.iter().find(|u| u.name == name);
        let h = user.map_or(DUMMY, |u| u.hash.as_str());
        let ok = PasswordHash::new(h).is_ok_and(|p| {
            Argon2::default()
                .verify_password(password.as_bytes(), &p)
                .is_ok()
        });
        user.filter(|_| ok)
    }
}
