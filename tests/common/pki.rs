//! A throwaway PKI made with rcgen: what TLS tests and `examples/test_pki`
//! write.

use std::path::Path;

use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair, KeyUsagePurpose};

fn ca(name: &str) -> Result<(String, Issuer<'static, KeyPair>), String> {
    let e = |e: rcgen::Error| e.to_string();
    let mut params = CertificateParams::new(Vec::<String>::new()).map_err(e)?;
    params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    params.distinguished_name.push(DnType::CommonName, name);
    params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let key = KeyPair::generate().map_err(e)?;
    let cert = params.self_signed(&key).map_err(e)?;
    Ok((cert.pem(), Issuer::new(params, key)))
}

fn leaf(
    issuer: &Issuer<'static, KeyPair>,
    names: &[&str],
    cn: &str,
) -> Result<(String, String), String> {
    let e = |e: rcgen::Error| e.to_string();
    let mut params =
        CertificateParams::new(names.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            .map_err(e)?;
    params.distinguished_name.push(DnType::CommonName, cn);
    params.use_authority_key_identifier_extension = true;
    let key = KeyPair::generate().map_err(e)?;
    let cert = params.signed_by(&key, issuer).map_err(e)?;
    Ok((cert.pem(), key.serialize_pem()))
}

/// Writes `ca.pem`, `server.pem`/`.key` (localhost, 127.0.0.1),
/// `cell-a.pem`/`.key`, `cell-b.pem`/`.key` and, signed by another CA,
/// `rogue.pem`/`.key` into `dir`.
pub fn write(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let put = |name: &str, text: &str| {
        std::fs::write(dir.join(name), text).map_err(|e| format!("{name}: {e}"))
    };
    let (ca_pem, issuer) = ca("graspd test CA")?;
    put("ca.pem", &ca_pem)?;
    let (c, k) = leaf(&issuer, &["localhost", "127.0.0.1"], "graspd")?;
    put("server.pem", &c)?;
    put("server.key", &k)?;
    for cell in ["cell-a", "cell-b"] {
        let (c, k) = leaf(&issuer, &[cell], cell)?;
        put(&format!("{cell}.pem"), &c)?;
        put(&format!("{cell}.key"), &k)?;
    }
    let (_, other) = ca("not graspd's CA")?;
    let (c, k) = leaf(&other, &["cell-a"], "cell-a")?;
    put("rogue.pem", &c)?;
    put("rogue.key", &k)?;
    Ok(())
}
