//! Certificates made for a test (`rcgen`): a CA and a server certificate it signed.

use std::path::{Path, PathBuf};

use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, DnType, IsCa, KeyPair};

/// A CA, and a certificate for `localhost` and 127.0.0.1 it signed: (CA PEM, cert PEM, key PEM).
pub fn certificates(serial_name: &str) -> (String, String, String) {
    let ca = certificate_authority(&format!("{serial_name} CA"));
    let mut leaf = CertificateParams::new(vec!["localhost".into(), "127.0.0.1".into()]).unwrap();
    leaf.distinguished_name.push(DnType::CommonName, serial_name);
    let key = KeyPair::generate().unwrap();
    let cert = leaf.signed_by(&key, &ca).unwrap();
    (ca.pem(), cert.pem(), key.serialize_pem())
}

/// `text` written to `dir/name`.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// [`certificates`] written into `dir` as `ca.pem`, `server.pem` and `server.key`.
pub fn write_certificates(
    dir: &Path,
    (ca, cert, key): &(String, String, String),
) -> (PathBuf, PathBuf, PathBuf) {
    (
        write(dir, "ca.pem", ca),
        write(dir, "server.pem", cert),
        write(dir, "server.key", key),
    )
}

/// A self-signed certificate authority named `name`.
pub fn certificate_authority(name: &str) -> CertifiedIssuer<'static, KeyPair> {
    let mut ca = CertificateParams::new(Vec::new()).unwrap();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.distinguished_name.push(DnType::CommonName, name);
    CertifiedIssuer::self_signed(ca, KeyPair::generate().unwrap()).unwrap()
}
