//! Where the feed goes: `tcp://HOST:PORT`, or `ssl://HOST:PORT` (also `tls://`) with the CA
//! that signed the server's certificate and this node's client certificate and key (PEM), as
//! real TAK servers require.

use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer, ServerName};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The PEM files of a TLS client identity.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TlsFiles {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

#[derive(Clone)]
pub struct Target {
    pub host: String,
    pub port: u16,
    /// The TLS client configuration (server checked against the CA, our certificate
    /// presented), or none for plain TCP.
    pub tls: Option<Arc<rustls::ClientConfig>>,
}

impl std::fmt::Debug for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let scheme = if self.tls.is_some() { "ssl" } else { "tcp" };
        write!(f, "{scheme}://{}:{}", self.host, self.port)
    }
}

#[derive(Debug, PartialEq, Eq)]
pub enum TargetError {
    /// Not `tcp://HOST:PORT` or `ssl://HOST:PORT`.
    Url(String),
    /// `ssl://` without the three files, or `tcp://` with them.
    Tls(String),
    /// A PEM file that cannot be read or holds no certificate or key.
    File { path: PathBuf, why: String },
}

impl std::fmt::Display for TargetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TargetError::Url(u) => write!(f, "{u:?} is not tcp://HOST:PORT or ssl://HOST:PORT"),
            TargetError::Tls(why) => write!(f, "{why}"),
            TargetError::File { path, why } => write!(f, "{}: {why}", path.display()),
        }
    }
}

impl std::error::Error for TargetError {}

fn file_error(path: &Path) -> impl Fn(rustls::pki_types::pem::Error) -> TargetError + '_ {
    move |e| TargetError::File {
        path: path.to_path_buf(),
        why: e.to_string(),
    }
}

fn tls_config(files: &TlsFiles) -> Result<rustls::ClientConfig, TargetError> {
    let mut roots = rustls::RootCertStore::empty();
    for c in CertificateDer::pem_file_iter(&files.ca).map_err(file_error(&files.ca))? {
        let c = c.map_err(file_error(&files.ca))?;
        roots.add(c).map_err(|e| TargetError::File {
            path: files.ca.clone(),
            why: e.to_string(),
        })?;
    }
    if roots.is_empty() {
        return Err(TargetError::File {
            path: files.ca.clone(),
            why: "no certificate".into(),
        });
    }
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(&files.cert)
        .map_err(file_error(&files.cert))?
        .collect::<Result<_, _>>()
        .map_err(file_error(&files.cert))?;
    if chain.is_empty() {
        return Err(TargetError::File {
            path: files.cert.clone(),
            why: "no certificate".into(),
        });
    }
    let key = PrivateKeyDer::from_pem_file(&files.key).map_err(file_error(&files.key))?;
    // ring, not aws-lc-rs: TAK servers negotiate classical key exchange, and aws-lc-rs's C
    // build would add minutes to every clean build; ring's provider is deprecated only for
    // lacking the post-quantum hybrid.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| TargetError::Tls(e.to_string()))?
        .with_root_certificates(roots)
        .with_client_auth_cert(chain, key)
        .map_err(|e| TargetError::Tls(format!("{}: {e}", files.key.display())))
}

/// An IP address, or a DNS name (labels of letters, digits and `-`) that does not look like
/// a broken IPv4 address: nothing with a user, a space or a path.
fn is_host(h: &str) -> bool {
    if h.parse::<std::net::IpAddr>().is_ok() {
        return true;
    }
    let labels: Vec<&str> = h.split('.').collect();
    let numeric = labels.iter().all(|l| l.chars().all(|c| c.is_ascii_digit()));
    !h.is_empty()
        && h.len() <= 253
        && !numeric
        && labels.iter().all(|l| {
            !l.is_empty()
                && l.len() <= 63
                && l.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
                && !l.starts_with('-')
                && !l.ends_with('-')
        })
}

impl Target {
    pub fn parse(url: &str, tls: Option<&TlsFiles>) -> Result<Target, TargetError> {
        let bad = || TargetError::Url(url.to_string());
        let (scheme, rest) = url.split_once("://").ok_or_else(bad)?;
        let (host, port) = rest.rsplit_once(':').ok_or_else(bad)?;
        let host = match host.strip_prefix('[') {
            Some(v6) => v6
                .strip_suffix(']')
                .filter(|h| h.parse::<std::net::Ipv6Addr>().is_ok())
                .ok_or_else(bad)?,
            None => host,
        };
        let port: u16 = port.parse().ok().filter(|p| *p != 0).ok_or_else(bad)?;
        if !is_host(host) {
            return Err(bad());
        }
        let tls = match (scheme, tls) {
            ("tcp", None) => None,
            ("ssl" | "tls", Some(files)) => {
                ServerName::try_from(host.to_string())
                    .map_err(|e| TargetError::Tls(format!("{host}: {e}")))?;
                Some(Arc::new(tls_config(files)?))
            }
            ("ssl" | "tls", None) => {
                return Err(TargetError::Tls(format!(
                    "{url}: TLS needs the CA, a client certificate and its key"
                )))
            }
            ("tcp", Some(_)) => {
                return Err(TargetError::Tls(format!(
                    "{url}: a client certificate needs ssl://"
                )))
            }
            _ => return Err(bad()),
        };
        Ok(Target {
            host: host.to_string(),
            port,
            tls,
        })
    }

    /// Whether the server is on this machine.
    pub fn on_loopback(&self) -> bool {
        self.host == "localhost"
            || self
                .host
                .parse::<std::net::IpAddr>()
                .is_ok_and(|a| a.is_loopback())
    }
}
