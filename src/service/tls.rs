//! TLS for the one port: rustls with the certificate and key the config
//! names, ALPN `h2` and `http/1.1`, and optionally client certificates
//! verified against a CA (mTLS), whose subject then names the caller.

use std::sync::Arc;

use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};

use super::config::TlsConfig;

/// ring, not aws-lc-rs: rustls 0.23.48 deprecates ring's provider for
/// lacking post-quantum key exchange, but aws-lc-rs needs cmake and a C
/// toolchain at build time and minutes of compiling; ring's X25519 and
/// P-256 are what robot PCs' clients (grpcio, Python's ssl) offer today.
#[allow(deprecated)]
pub fn provider() -> rustls::crypto::CryptoProvider {
    rustls::crypto::ring::default_provider()
}

fn certs(key: &str, path: &str) -> Result<Vec<CertificateDer<'static>>, String> {
    let certs: Vec<_> = CertificateDer::pem_file_iter(path)
        .map_err(|e| format!("{key}: {path}: {e}"))?
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{key}: {path}: {e}"))?;
    if certs.is_empty() {
        return Err(format!("{key}: {path}: no PEM certificate in it"));
    }
    Ok(certs)
}

/// The acceptor for `tls`, or an error naming the key and the file.
pub fn acceptor(tls: &TlsConfig) -> Result<tokio_rustls::TlsAcceptor, String> {
    let provider = Arc::new(provider());
    let chain = certs("tls.cert", &tls.cert)?;
    let key =
        PrivateKeyDer::from_pem_file(&tls.key).map_err(|e| format!("tls.key: {}: {e}", tls.key))?;
    let builder = rustls::ServerConfig::builder_with_provider(Arc::clone(&provider))
        .with_safe_default_protocol_versions()
        .map_err(|e| format!("tls: {e}"))?;
    let builder = match &tls.client_ca {
        Some(path) => {
            let mut roots = rustls::RootCertStore::empty();
            for c in certs("tls.client_ca", path)? {
                roots
                    .add(c)
                    .map_err(|e| format!("tls.client_ca: {path}: {e}"))?;
            }
            let verifier = rustls::server::WebPkiClientVerifier::builder_with_provider(
                Arc::new(roots),
                provider,
            );
            let verifier = if tls.require_client_cert {
                verifier
            } else {
                verifier.allow_unauthenticated()
            };
            builder.with_client_cert_verifier(
                verifier
                    .build()
                    .map_err(|e| format!("tls.client_ca: {path}: {e}"))?,
            )
        }
        None => builder.with_no_client_auth(),
    };
    let mut config = builder.with_single_cert(chain, key).map_err(|e| {
        format!(
            "tls.key: {} does not fit tls.cert {}: {e}",
            tls.key, tls.cert
        )
    })?;
    config.alpn_protocols = vec![b"h2".to_vec(), b"http/1.1".to_vec()];
    Ok(tokio_rustls::TlsAcceptor::from(Arc::new(config)))
}

/// The subject of a verified client certificate, RFC 4514 style
/// (`CN=cell7, O=plant`), or `None` when there is none or it does not parse.
pub fn subject(peer: Option<&[CertificateDer<'_>]>) -> Option<String> {
    let leaf = peer?.first()?;
    let (_, cert) = x509_parser::parse_x509_certificate(leaf.as_ref()).ok()?;
    Some(cert.subject().to_string())
}
