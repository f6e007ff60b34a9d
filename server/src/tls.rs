//! TLS of the gRPC listener (rustls through tonic): the server's certificate chain and key
//! (`tls_cert`, `tls_key`) and, for mutual TLS, the CA that signs the client certificates
//! (`tls_client_ca`). The PEM files are read and checked once at start, so a missing or invalid
//! file stops the server with its path and the reason.

use std::path::{Path, PathBuf};
use std::time::Duration;

use rustls_pki_types::pem::PemObject as _;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};
use tonic::transport::{Certificate, Identity, ServerTlsConfig};

/// How long a client may take over the TLS handshake before the connection is dropped.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// A TLS file that cannot be used, with the field, the path and the reason.
#[derive(Debug, thiserror::Error)]
pub enum TlsFileError {
    /// The file could not be read.
    #[error("{field} {path}: cannot read: {source}")]
    Read {
        /// The config field naming the file.
        field: &'static str,
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is not what the field needs.
    #[error("{field} {path}: {problem}")]
    Invalid {
        /// The config field naming the file.
        field: &'static str,
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
}

/// The TLS files of the listener; checked by [`TlsFiles::server_config`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// PEM certificate chain of the server, leaf first.
    pub cert: PathBuf,
    /// PEM private key of the server (PKCS#8, PKCS#1 or SEC1).
    pub key: PathBuf,
    /// PEM CA certificates that sign client certificates; with it, a client must present one.
    pub client_ca: Option<PathBuf>,
}

impl TlsFiles {
    /// Reads and checks the files and makes tonic's server TLS configuration.
    pub fn server_config(&self) -> Result<ServerTlsConfig, TlsFileError> {
        let cert = read("tls_cert", &self.cert)?;
        certificates("tls_cert", &self.cert, &cert)?;
        let key = read("tls_key", &self.key)?;
        PrivateKeyDer::from_pem_slice(&key).map_err(|err| TlsFileError::Invalid {
            field: "tls_key",
            path: self.key.clone(),
            problem: format!("no PEM private key: {err}"),
        })?;
        let mut config = ServerTlsConfig::new()
            .identity(Identity::from_pem(cert, key))
            .timeout(HANDSHAKE_TIMEOUT);
        if let Some(path) = &self.client_ca {
            let ca = read("tls_client_ca", path)?;
            certificates("tls_client_ca", path, &ca)?;
            config = config.client_ca_root(Certificate::from_pem(ca));
        }
        Ok(config)
    }
}

fn read(field: &'static str, path: &Path) -> Result<Vec<u8>, TlsFileError> {
    std::fs::read(path).map_err(|source| TlsFileError::Read {
        field,
        path: path.to_owned(),
        source,
    })
}

/// How many certificates the PEM text holds: at least one, each well-formed.
fn certificates(field: &'static str, path: &Path, pem: &[u8]) -> Result<usize, TlsFileError> {
    let invalid = |problem: String| TlsFileError::Invalid {
        field,
        path: path.to_owned(),
        problem,
    };
    let mut count = 0;
    for cert in CertificateDer::pem_slice_iter(pem) {
        cert.map_err(|err| invalid(format!("invalid PEM certificate: {err}")))?;
        count += 1;
    }
    if count == 0 {
        return Err(invalid(
            "no PEM certificate (BEGIN CERTIFICATE) found".to_owned(),
        ));
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn files(dir: &Path, cert: &str, key: &str, ca: Option<&str>) -> TlsFiles {
        std::fs::write(dir.join("cert.pem"), cert).unwrap();
        std::fs::write(dir.join("key.pem"), key).unwrap();
        if let Some(ca) = ca {
            std::fs::write(dir.join("ca.pem"), ca).unwrap();
        }
        TlsFiles {
            cert: dir.join("cert.pem"),
            key: dir.join("key.pem"),
            client_ca: ca.map(|_| dir.join("ca.pem")),
        }
    }

    // Well-formed PEM framing around bytes that are no certificate: the PEM layer accepts it,
    // rustls refuses it later, when the acceptor is built.
    const FAKE_CERT: &str = "-----BEGIN CERTIFICATE-----\nAAEC\n-----END CERTIFICATE-----\n";
    const FAKE_KEY: &str = "-----BEGIN PRIVATE KEY-----\nAAEC\n-----END PRIVATE KEY-----\n";

    #[test]
    fn errors_name_the_field_and_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let missing = TlsFiles {
            cert: dir.path().join("absent.pem"),
            key: dir.path().join("key.pem"),
            client_ca: None,
        };
        let err = missing.server_config().unwrap_err().to_string();
        assert!(
            err.contains("tls_cert") && err.contains("absent.pem"),
            "{err}"
        );

        let err = files(dir.path(), "not pem", FAKE_KEY, None)
            .server_config()
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("tls_cert") && err.contains("no PEM certificate"),
            "{err}"
        );

        let err = files(dir.path(), FAKE_CERT, FAKE_CERT, None)
            .server_config()
            .unwrap_err()
            .to_string();
        assert!(err.contains("tls_key") && err.contains("key.pem"), "{err}");

        let err = files(dir.path(), FAKE_CERT, FAKE_KEY, Some("# empty\n"))
            .server_config()
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("tls_client_ca") && err.contains("ca.pem"),
            "{err}"
        );

        assert!(
            files(dir.path(), FAKE_CERT, FAKE_KEY, Some(FAKE_CERT))
                .server_config()
                .is_ok()
        );
    }
}
