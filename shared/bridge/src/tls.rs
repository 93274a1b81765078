//! Checks of the TLS files before the link starts: the private key is not readable by group or
//! others; this device's certificate has this side's role in its CN (`<role>.<device>`), is
//! issued by the configured CA and is valid now; certificates that expire soon are reported.
//! The pure parts (role check, expiry classification) are separate from the file reading.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use x509_parser::prelude::*;

use crate::side::Side;

/// Seconds per day.
const DAY_S: i64 = 86_400;

/// Why a CN is not an identity of the expected role.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IdentityError {
    /// The CN is not `<role>.<device>`.
    #[error("common name {cn:?} is not <role>.<device> (role station or vehicle, device [A-Za-z0-9_-]{{1,63}})")]
    Format {
        /// The CN.
        cn: String,
    },
    /// The CN names another role.
    #[error("common name {cn:?} has role {got:?}, expected {expected:?}")]
    WrongRole {
        /// The CN.
        cn: String,
        /// Role in the CN.
        got: String,
        /// Role expected.
        expected: &'static str,
    },
}

/// Checks that `cn` is `<role of side>.<device>`.
pub fn check_role(cn: &str, side: Side) -> Result<(), IdentityError> {
    let format = || IdentityError::Format { cn: cn.to_string() };
    let (role, device) = cn.split_once('.').ok_or_else(format)?;
    let device_ok = !device.is_empty()
        && device.len() <= 63
        && device
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if !device_ok || !matches!(role, "station" | "vehicle") {
        return Err(format());
    }
    if role != side.role() {
        return Err(IdentityError::WrongRole {
            cn: cn.to_string(),
            got: role.to_string(),
            expected: side.role(),
        });
    }
    Ok(())
}

/// A certificate's validity relative to now.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "state")]
pub enum Expiry {
    /// Valid for more than the warning period.
    Valid {
        /// Whole days left.
        days_left: i64,
    },
    /// Valid, but expires within the warning period.
    ExpiresSoon {
        /// Whole days left.
        days_left: i64,
    },
    /// Expired.
    Expired {
        /// Whole days since.
        days_ago: i64,
    },
    /// Not valid yet (clock wrong, or issued for the future).
    NotYetValid,
}

/// Classifies a validity period at Unix time `now_s` with a warning period of `warn_days`.
pub fn expiry(not_before_s: i64, not_after_s: i64, now_s: i64, warn_days: u32) -> Expiry {
    if now_s < not_before_s {
        Expiry::NotYetValid
    } else if now_s > not_after_s {
        Expiry::Expired {
            days_ago: (now_s - not_after_s) / DAY_S,
        }
    } else {
        let days_left = (not_after_s - now_s) / DAY_S;
        if days_left < warn_days as i64 {
            Expiry::ExpiresSoon { days_left }
        } else {
            Expiry::Valid { days_left }
        }
    }
}

/// What is wrong with the TLS files.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    /// A file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The private key may be read by group or others.
    #[error(
        "private key {path} is readable by group or others (mode {mode:o}): run `chmod 600 {path}`"
    )]
    KeyPermissions {
        /// File.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// No certificate in a PEM file, or one that does not parse.
    #[error("{path}: {message}")]
    Certificate {
        /// File.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The device certificate's CN is not this side's identity.
    #[error("{path}: {source}")]
    Identity {
        /// File.
        path: PathBuf,
        /// Why.
        source: IdentityError,
    },
    /// The device certificate is not issued by any CA of the CA file.
    #[error("{cert} is not issued by a CA in {ca}")]
    NotIssuedByCa {
        /// Device certificate.
        cert: PathBuf,
        /// CA file.
        ca: PathBuf,
    },
    /// A certificate is expired or not valid yet.
    #[error("{path}: certificate {cn:?} is {state:?}")]
    Validity {
        /// File.
        path: PathBuf,
        /// Its CN.
        cn: String,
        /// Its state.
        state: Expiry,
    },
}

/// Refuses a private key file that group or others may read (or write).
pub fn check_key_file(path: &Path) -> Result<(), TlsError> {
    let meta = std::fs::metadata(path).map_err(|source| TlsError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(TlsError::KeyPermissions {
            path: path.to_path_buf(),
            mode,
        });
    }
    Ok(())
}

/// The parts of a certificate the checks use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CertSummary {
    /// Subject CN, if any.
    pub common_name: Option<String>,
    /// Subject, printed.
    pub subject: String,
    /// Issuer, printed.
    pub issuer: String,
    /// Start of validity, Unix s.
    pub not_before_s: i64,
    /// End of validity, Unix s.
    pub not_after_s: i64,
    /// Basic constraints CA.
    pub is_ca: bool,
    /// DER encoding.
    pub der: Vec<u8>,
}

/// Every certificate in the PEM file `path`.
pub fn read_certs(path: &Path) -> Result<Vec<CertSummary>, TlsError> {
    let bytes = std::fs::read(path).map_err(|source| TlsError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |message: String| TlsError::Certificate {
        path: path.to_path_buf(),
        message,
    };
    let mut out = Vec::new();
    for pem in Pem::iter_from_buffer(&bytes) {
        let pem = pem.map_err(|e| bad(format!("bad PEM: {e}")))?;
        if pem.label != "CERTIFICATE" {
            continue;
        }
        let cert = pem
            .parse_x509()
            .map_err(|e| bad(format!("bad certificate: {e}")))?;
        out.push(CertSummary {
            common_name: cert
                .subject()
                .iter_common_name()
                .next()
                .and_then(|cn| cn.as_str().ok())
                .map(str::to_string),
            subject: cert.subject().to_string(),
            issuer: cert.issuer().to_string(),
            not_before_s: cert.validity().not_before.timestamp(),
            not_after_s: cert.validity().not_after.timestamp(),
            is_ca: cert.is_ca(),
            der: pem.contents.clone(),
        });
    }
    if out.is_empty() {
        return Err(bad("no CERTIFICATE block".into()));
    }
    Ok(out)
}

/// Whether `cert_der` carries a valid signature of one of the certificates in `ca_ders`.
pub fn issued_by_any(cert_der: &[u8], ca_ders: &[&[u8]]) -> bool {
    let Ok((_, cert)) = parse_x509_certificate(cert_der) else {
        return false;
    };
    ca_ders.iter().any(|ca| {
        parse_x509_certificate(ca).is_ok_and(|(_, ca)| {
            cert.issuer() == ca.subject() && cert.verify_signature(Some(ca.public_key())).is_ok()
        })
    })
}

/// The result of [`check_files`]: this device's identity and what to warn about.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsReport {
    /// This device's CN.
    pub common_name: String,
    /// Certificates (device and CAs) and their validity, for warnings and logs.
    pub validity: Vec<(PathBuf, String, Expiry)>,
}

impl TlsReport {
    /// Certificates that expire within the warning period: `(file, CN, days left)`.
    pub fn expiring(&self) -> Vec<(PathBuf, String, i64)> {
        self.validity
            .iter()
            .filter_map(|(p, cn, e)| match e {
                Expiry::ExpiresSoon { days_left } => Some((p.clone(), cn.clone(), *days_left)),
                _ => None,
            })
            .collect()
    }
}

/// Checks the key, certificate and CA files of `side` at Unix time `now_s`.
pub fn check_files(
    ca: &Path,
    cert: &Path,
    key: &Path,
    side: Side,
    now_s: i64,
    warn_days: u32,
) -> Result<TlsReport, TlsError> {
    check_key_file(key)?;
    let cas = read_certs(ca)?;
    let device = read_certs(cert)?;
    let own = &device[0];
    let cn = own
        .common_name
        .clone()
        .ok_or_else(|| TlsError::Certificate {
            path: cert.to_path_buf(),
            message: "the certificate has no CN".into(),
        })?;
    check_role(&cn, side).map_err(|source| TlsError::Identity {
        path: cert.to_path_buf(),
        source,
    })?;
    let ca_ders: Vec<&[u8]> = cas.iter().filter(|c| c.is_ca).map(|c| &c.der[..]).collect();
    if !issued_by_any(&own.der, &ca_ders) {
        return Err(TlsError::NotIssuedByCa {
            cert: cert.to_path_buf(),
            ca: ca.to_path_buf(),
        });
    }
    let mut validity = Vec::new();
    for (path, c) in std::iter::once((cert, own)).chain(cas.iter().map(|c| (ca, c))) {
        let state = expiry(c.not_before_s, c.not_after_s, now_s, warn_days);
        let name = c.common_name.clone().unwrap_or_else(|| c.subject.clone());
        if matches!(state, Expiry::Expired { .. } | Expiry::NotYetValid) && path == cert {
            return Err(TlsError::Validity {
                path: path.to_path_buf(),
                cn: name,
                state,
            });
        }
        validity.push((path.to_path_buf(), name, state));
    }
    Ok(TlsReport {
        common_name: cn,
        validity,
    })
}

/// Unix time now, s.
pub fn unix_now_s() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_are_read_from_the_common_name() {
        assert!(check_role("station.op-desk_1", Side::Station).is_ok());
        assert!(matches!(
            check_role("station.op", Side::Vehicle),
            Err(IdentityError::WrongRole { .. })
        ));
        for bad in [
            "station",
            "station.",
            ".x",
            "robot.x",
            "vehicle.a.b",
            "vehicle.a b",
        ] {
            assert!(
                matches!(
                    check_role(bad, Side::Vehicle),
                    Err(IdentityError::Format { .. })
                ),
                "{bad}"
            );
        }
    }

    #[test]
    fn expiry_classes() {
        let d = DAY_S;
        assert_eq!(
            expiry(0, 100 * d, 50 * d, 30),
            Expiry::Valid { days_left: 50 }
        );
        assert_eq!(
            expiry(0, 100 * d, 80 * d, 30),
            Expiry::ExpiresSoon { days_left: 20 }
        );
        assert_eq!(
            expiry(0, 100 * d, 102 * d, 30),
            Expiry::Expired { days_ago: 2 }
        );
        assert_eq!(expiry(10 * d, 100 * d, 0, 30), Expiry::NotYetValid);
    }

    #[test]
    fn a_group_readable_key_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("k.key");
        std::fs::write(&p, "x").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o640)).unwrap();
        let e = check_key_file(&p).unwrap_err();
        assert!(
            matches!(e, TlsError::KeyPermissions { mode: 0o640, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("chmod 600"), "{e}");
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert!(check_key_file(&p).is_ok());
    }
}
