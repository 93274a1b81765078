//! Parsing of the serial joystick spec `PATH[@BAUD]` (after the `serial:` prefix of
//! `--joystick`), e.g. `/dev/ttyACM0`, `/dev/ttyUSB0@230400`, `/tmp/joy@115200`.

use std::path::PathBuf;
use std::str::FromStr;

/// Baud rate used when the spec names none (ignored by USB CDC-ACM devices and ptys).
pub const DEFAULT_BAUD: u32 = 115_200;

/// Where the joystick is and how fast it talks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialSpec {
    /// Device path (`/dev/ttyUSB*`, `/dev/ttyACM*`, a pty, or a symlink to one).
    pub path: PathBuf,
    /// Baud rate, 8N1, no flow control.
    pub baud: u32,
}

/// Why a serial spec was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SerialSpecError {
    /// The path part is empty.
    #[error("serial spec `{spec}`: empty device path")]
    EmptyPath {
        /// The spec as given.
        spec: String,
    },
    /// The part after `@` is not a baud rate in 50..=4_000_000.
    #[error("serial spec `{spec}`: baud `{baud}` is not an integer in 50..=4000000")]
    BadBaud {
        /// The spec as given.
        spec: String,
        /// The text after `@`.
        baud: String,
    },
}

impl FromStr for SerialSpec {
    type Err = SerialSpecError;

    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let (path, baud) = match spec.rsplit_once('@') {
            Some((path, baud_text)) => {
                let baud = baud_text
                    .parse::<u32>()
                    .ok()
                    .filter(|b| (50..=4_000_000).contains(b))
                    .ok_or_else(|| SerialSpecError::BadBaud {
                        spec: spec.to_string(),
                        baud: baud_text.to_string(),
                    })?;
                (path, baud)
            }
            None => (spec, DEFAULT_BAUD),
        };
        if path.is_empty() {
            return Err(SerialSpecError::EmptyPath {
                spec: spec.to_string(),
            });
        }
        Ok(SerialSpec {
            path: PathBuf::from(path),
            baud,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_alone_uses_the_default_baud() {
        let s: SerialSpec = "/dev/ttyACM0".parse().unwrap();
        assert_eq!(s.path, PathBuf::from("/dev/ttyACM0"));
        assert_eq!(s.baud, DEFAULT_BAUD);
    }

    #[test]
    fn baud_after_at() {
        let s: SerialSpec = "/dev/ttyUSB1@230400".parse().unwrap();
        assert_eq!(s.path, PathBuf::from("/dev/ttyUSB1"));
        assert_eq!(s.baud, 230_400);
    }

    #[test]
    fn bad_baud_and_empty_path_are_named() {
        assert!(matches!(
            "/dev/ttyUSB0@fast".parse::<SerialSpec>(),
            Err(SerialSpecError::BadBaud { baud, .. }) if baud == "fast"
        ));
        assert!(matches!(
            "@9600".parse::<SerialSpec>(),
            Err(SerialSpecError::EmptyPath { .. })
        ));
        assert!("/dev/x@0".parse::<SerialSpec>().is_err());
    }
}
