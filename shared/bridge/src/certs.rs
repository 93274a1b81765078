//! A private CA and device certificates (rcgen): one certificate per device, CN
//! `<role>.<device>` (role `station` or `vehicle`), usable as TLS client and server, ECDSA P-256,
//! signed by the CA. Keys are written with mode 0600; existing files are never overwritten
//! unless asked.

use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use time::{Duration, OffsetDateTime};

use crate::side::Side;

/// A certificate and its private key, PEM.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CertAndKey {
    /// Certificate, PEM.
    pub cert_pem: String,
    /// Private key (PKCS#8), PEM.
    pub key_pem: String,
}

/// Why a certificate could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum CertError {
    /// rcgen refused the parameters or the CA.
    #[error("{what}: {source}")]
    Rcgen {
        /// What was being done.
        what: &'static str,
        /// rcgen's error.
        source: rcgen::Error,
    },
    /// The device name is not usable in a CN.
    #[error(transparent)]
    Identity(#[from] crate::tls::IdentityError),
    /// Validity out of range.
    #[error("validity must be 1 to 36500 days, got {0}")]
    Days(u32),
    /// A file exists and `force` was not given.
    #[error("{0} exists (use --force to overwrite)")]
    Exists(PathBuf),
    /// Writing failed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Reading the CA failed.
    #[error("cannot read {path}: {source}")]
    Read {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
}

fn rc(what: &'static str) -> impl FnOnce(rcgen::Error) -> CertError {
    move |source| CertError::Rcgen { what, source }
}

fn validity(days: u32) -> Result<(OffsetDateTime, OffsetDateTime), CertError> {
    if !(1..=36_500).contains(&days) {
        return Err(CertError::Days(days));
    }
    let now = OffsetDateTime::now_utc();
    // Start an hour back so that a peer whose clock is a little behind accepts it.
    Ok((now - Duration::hours(1), now + Duration::days(days as i64)))
}

/// A new self-signed CA named `name`, valid `days`.
pub fn make_ca(name: &str, days: u32) -> Result<CertAndKey, CertError> {
    let (from, to) = validity(days)?;
    let mut p = CertificateParams::new(Vec::<String>::new()).map_err(rc("CA parameters"))?;
    p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    p.distinguished_name.push(DnType::CommonName, name);
    p.distinguished_name
        .push(DnType::OrganizationName, "hsc teleoperation");
    p.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    p.not_before = from;
    p.not_after = to;
    let key = KeyPair::generate().map_err(rc("CA key"))?;
    let cert = p.self_signed(&key).map_err(rc("CA certificate"))?;
    Ok(CertAndKey {
        cert_pem: cert.pem(),
        key_pem: key.serialize_pem(),
    })
}

/// A device certificate for `role` and `device` (CN `<role>.<device>`), with subject
/// alternative names `sans` (IP addresses or DNS names the device is reached at; the vehicle
/// checks the station's), signed by `ca`, valid `days`.
pub fn make_device(
    ca: &CertAndKey,
    role: Side,
    device: &str,
    sans: &[String],
    days: u32,
) -> Result<CertAndKey, CertError> {
    let cn = format!("{}.{device}", role.role());
    crate::tls::check_role(&cn, role)?;
    let (from, to) = validity(days)?;
    let ca_key = KeyPair::from_pem(&ca.key_pem).map_err(rc("CA key"))?;
    let issuer = Issuer::from_ca_cert_pem(&ca.cert_pem, ca_key).map_err(rc("CA certificate"))?;
    let mut p = CertificateParams::new(sans.to_vec()).map_err(rc("subject alternative names"))?;
    p.distinguished_name.push(DnType::CommonName, cn.as_str());
    p.distinguished_name
        .push(DnType::OrganizationName, "hsc teleoperation");
    p.is_ca = IsCa::ExplicitNoCa;
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    p.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    p.use_authority_key_identifier_extension = true;
    p.not_before = from;
    p.not_after = to;
    let key = KeyPair::generate().map_err(rc("device key"))?;
    let cert = p
        .signed_by(&key, &issuer)
        .map_err(rc("device certificate"))?;
    Ok(CertAndKey {
        cert_pem: cert.pem(),
        key_pem: key.serialize_pem(),
    })
}

/// Reads a certificate and key pair from PEM files.
pub fn read_pair(cert: &Path, key: &Path) -> Result<CertAndKey, CertError> {
    let read = |p: &Path| {
        std::fs::read_to_string(p).map_err(|source| CertError::Read {
            path: p.to_path_buf(),
            source,
        })
    };
    Ok(CertAndKey {
        cert_pem: read(cert)?,
        key_pem: read(key)?,
    })
}

fn write_file(path: &Path, text: &str, mode: u32, force: bool) -> Result<(), CertError> {
    if path.exists() && !force {
        return Err(CertError::Exists(path.to_path_buf()));
    }
    let err = |source| CertError::Write {
        path: path.to_path_buf(),
        source,
    };
    let _ = std::fs::remove_file(path);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .map_err(err)?;
    f.write_all(text.as_bytes()).map_err(err)?;
    f.sync_all().map_err(err)
}

/// Writes `<dir>/<stem>.pem` (mode 0644) and `<dir>/<stem>.key` (mode 0600); returns both paths.
pub fn write_pair(
    dir: &Path,
    stem: &str,
    pair: &CertAndKey,
    force: bool,
) -> Result<(PathBuf, PathBuf), CertError> {
    std::fs::create_dir_all(dir).map_err(|source| CertError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let cert = dir.join(format!("{stem}.pem"));
    let key = dir.join(format!("{stem}.key"));
    write_file(&key, &pair.key_pem, 0o600, force)?;
    write_file(&cert, &pair.cert_pem, 0o644, force)?;
    Ok((cert, key))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tls::{check_files, issued_by_any, read_certs, unix_now_s, TlsError};

    #[test]
    fn device_certificates_carry_the_role_and_check_against_their_ca() {
        let d = tempfile::tempdir().unwrap();
        let ca = make_ca("test CA", 20).unwrap();
        let st = make_device(&ca, Side::Station, "desk", &["10.0.0.1".into()], 10).unwrap();
        let (ca_pem, _) = write_pair(d.path(), "ca", &ca, false).unwrap();
        let (st_pem, st_key) = write_pair(d.path(), "station.desk", &st, false).unwrap();
        let report =
            check_files(&ca_pem, &st_pem, &st_key, Side::Station, unix_now_s(), 30).unwrap();
        assert_eq!(report.common_name, "station.desk");
        assert_eq!(
            report.expiring().len(),
            2,
            "10 and 20 days are inside 30 days: {report:?}"
        );
        // The same certificate is not a vehicle identity.
        let e =
            check_files(&ca_pem, &st_pem, &st_key, Side::Vehicle, unix_now_s(), 30).unwrap_err();
        assert!(matches!(e, TlsError::Identity { .. }), "{e}");
        // A certificate of another CA is refused.
        let other = make_ca("other CA", 30).unwrap();
        let (other_pem, _) = write_pair(d.path(), "other", &other, false).unwrap();
        let e =
            check_files(&other_pem, &st_pem, &st_key, Side::Station, unix_now_s(), 1).unwrap_err();
        assert!(matches!(e, TlsError::NotIssuedByCa { .. }), "{e}");
        let st_der = &read_certs(&st_pem).unwrap()[0].der;
        let ca_der = &read_certs(&ca_pem).unwrap()[0].der;
        assert!(issued_by_any(st_der, &[ca_der]));
        // Existing files are kept unless forced.
        assert!(matches!(
            write_pair(d.path(), "ca", &ca, false),
            Err(CertError::Exists(_))
        ));
        assert!(write_pair(d.path(), "ca", &ca, true).is_ok());
    }

    #[test]
    fn bad_device_names_and_validity_are_refused() {
        let ca = make_ca("test CA", 30).unwrap();
        assert!(matches!(
            make_device(&ca, Side::Vehicle, "a.b", &[], 10),
            Err(CertError::Identity(_))
        ));
        assert!(matches!(
            make_device(&ca, Side::Vehicle, "car", &[], 0),
            Err(CertError::Days(0))
        ));
    }
}
