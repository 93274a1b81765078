//! The `--joystick SPEC` option: which [`ForceSource`] the master reads.
//!
//! Syntax (one source per run):
//! - `scripted:constant:F1,F2` - constant forces, N (e.g. `scripted:constant:15,0`);
//! - `scripted:steps:T=F1,F2;T=F1,F2;...` - piecewise constant from each time T (s);
//! - `scripted:sine:A1,A2,FREQ_HZ` - sines of amplitude A1, A2 (N);
//! - `scripted:csv:PATH` - CSV rows `t,f1,f2` (linear interpolation);
//! - `serial:PATH[@BAUD]` - the serial haptic joystick (`/dev/ttyACM0`, `/dev/ttyUSB0@230400`, or the
//!   emulator's pty or symlink; see [`crate::serial_source`] and `firmware-proto/PROTOCOL.md`).

use std::path::PathBuf;

use master_core::force_source::ForceSource;
use master_core::scripted::{
    CsvProfileError, ForcePoint, ForceProfile, ProfileError, ScriptedSource,
};

/// A parsed `--joystick` value.
#[derive(Debug, Clone, PartialEq)]
pub enum JoystickSpec {
    /// A scripted profile given inline.
    Scripted(ForceProfile),
    /// A scripted CSV profile (read when the source is opened).
    ScriptedCsv(PathBuf),
    /// A serial device or pty.
    Serial(PathBuf),
}

/// Why a `--joystick` value or its source is unusable.
#[derive(Debug, thiserror::Error)]
pub enum JoystickError {
    /// The spec does not follow the syntax.
    #[error("--joystick {spec:?}: {message} (expected scripted:constant:F1,F2 | scripted:steps:T=F1,F2;... | scripted:sine:A1,A2,FREQ_HZ | scripted:csv:PATH | serial:PATH)")]
    Syntax {
        /// The spec.
        spec: String,
        /// What is wrong.
        message: String,
    },
    /// The inline profile is invalid.
    #[error("--joystick {spec:?}: {source}")]
    Profile {
        /// The spec.
        spec: String,
        /// Cause.
        source: ProfileError,
    },
    /// The CSV file is invalid.
    #[error(transparent)]
    Csv(#[from] CsvProfileError),
    /// The serial spec is invalid.
    #[error(transparent)]
    SerialSpec(#[from] crate::serial_source::SerialSpecError),
    /// The serial source could not be started.
    #[error(transparent)]
    SerialStart(#[from] crate::serial_source::SerialSourceError),
    /// The source kind is not available in this build.
    #[error("--joystick {spec:?}: {message}")]
    Unavailable {
        /// The spec.
        spec: String,
        /// Why.
        message: String,
    },
}

fn numbers(spec: &str, s: &str, n: usize) -> Result<Vec<f64>, JoystickError> {
    let syntax = |message: String| JoystickError::Syntax {
        spec: spec.to_string(),
        message,
    };
    let vals: Vec<f64> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f64>()
                .map_err(|_| syntax(format!("{:?} is not a number", x.trim())))
        })
        .collect::<Result<_, _>>()?;
    if vals.len() != n {
        return Err(syntax(format!(
            "expected {n} comma-separated numbers in {s:?}, got {}",
            vals.len()
        )));
    }
    if let Some(v) = vals.iter().find(|v| !v.is_finite()) {
        return Err(syntax(format!("values must be finite, got {v}")));
    }
    Ok(vals)
}

impl std::str::FromStr for JoystickSpec {
    type Err = JoystickError;

    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let syntax = |message: &str| JoystickError::Syntax {
            spec: spec.to_string(),
            message: message.to_string(),
        };
        let profile = |p: ForceProfile| -> Result<Self, JoystickError> {
            p.validate().map_err(|source| JoystickError::Profile {
                spec: spec.to_string(),
                source,
            })?;
            Ok(JoystickSpec::Scripted(p))
        };
        if let Some(path) = spec.strip_prefix("serial:") {
            if path.is_empty() {
                return Err(syntax("serial: needs a device path"));
            }
            return Ok(JoystickSpec::Serial(PathBuf::from(path)));
        }
        let Some(rest) = spec.strip_prefix("scripted:") else {
            return Err(syntax("unknown source kind"));
        };
        let (kind, args) = rest
            .split_once(':')
            .ok_or_else(|| syntax("missing ':' after the profile kind"))?;
        match kind {
            "constant" => {
                let v = numbers(spec, args, 2)?;
                profile(ForceProfile::Constant {
                    f1_n: v[0],
                    f2_n: v[1],
                })
            }
            "sine" => {
                let v = numbers(spec, args, 3)?;
                profile(ForceProfile::Sine {
                    amp1_n: v[0],
                    amp2_n: v[1],
                    freq_hz: v[2],
                })
            }
            "steps" => {
                let mut points = Vec::new();
                for step in args.split(';').filter(|s| !s.trim().is_empty()) {
                    let (t, f) = step
                        .split_once('=')
                        .ok_or_else(|| syntax("each step is T=F1,F2"))?;
                    let t = numbers(spec, t, 1)?[0];
                    let f = numbers(spec, f, 2)?;
                    points.push(ForcePoint {
                        t_s: t,
                        f1_n: f[0],
                        f2_n: f[1],
                    });
                }
                profile(ForceProfile::Steps(points))
            }
            "csv" => {
                if args.is_empty() {
                    return Err(syntax("scripted:csv: needs a file path"));
                }
                Ok(JoystickSpec::ScriptedCsv(PathBuf::from(args)))
            }
            _ => Err(syntax("unknown scripted profile kind")),
        }
    }
}

impl JoystickSpec {
    /// Opens the source. Serial sources are provided by the firmware-proto issue.
    pub fn open(&self) -> Result<Box<dyn ForceSource>, JoystickError> {
        match self {
            JoystickSpec::Scripted(p) => Ok(Box::new(ScriptedSource::new(p.clone()).map_err(
                |source| JoystickError::Profile {
                    spec: format!("{p:?}"),
                    source,
                },
            )?)),
            JoystickSpec::ScriptedCsv(path) => {
                let p = ForceProfile::from_csv(path)?;
                Ok(Box::new(ScriptedSource::new(p.clone()).map_err(
                    |source| JoystickError::Profile {
                        spec: format!("scripted:csv:{}", path.display()),
                        source,
                    },
                )?))
            }
            JoystickSpec::Serial(path) => {
                let spec: crate::serial_source::SerialSpec = path.to_string_lossy().parse()?;
                let config = crate::serial_source::SerialSourceConfig::new(spec);
                Ok(Box::new(crate::serial_source::SerialForceSource::start(
                    config,
                )?))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_kind() {
        assert_eq!(
            "scripted:constant:15,-2".parse::<JoystickSpec>().unwrap(),
            JoystickSpec::Scripted(ForceProfile::Constant {
                f1_n: 15.0,
                f2_n: -2.0
            })
        );
        assert!(matches!(
            "scripted:sine:10,0,0.5".parse::<JoystickSpec>().unwrap(),
            JoystickSpec::Scripted(ForceProfile::Sine { .. })
        ));
        match "scripted:steps:0=10,0;2.5=0,5"
            .parse::<JoystickSpec>()
            .unwrap()
        {
            JoystickSpec::Scripted(ForceProfile::Steps(p)) => assert_eq!(p.len(), 2),
            other => panic!("{other:?}"),
        }
        assert_eq!(
            "scripted:csv:/tmp/f.csv".parse::<JoystickSpec>().unwrap(),
            JoystickSpec::ScriptedCsv("/tmp/f.csv".into())
        );
        assert_eq!(
            "serial:/dev/ttyACM0".parse::<JoystickSpec>().unwrap(),
            JoystickSpec::Serial("/dev/ttyACM0".into())
        );
    }

    #[test]
    fn rejects_bad_specs_with_a_clear_message() {
        for (spec, needle) in [
            ("scripted:constant:NaN,0", "finite"),
            ("scripted:constant:1", "expected 2"),
            ("scripted:constant:a,b", "not a number"),
            ("scripted:sine:1,1,0", "frequency"),
            ("scripted:steps:1=0,0;1=1,1", "strictly increasing"),
            ("scripted:wobble:1", "unknown scripted profile"),
            ("usb:3", "unknown source kind"),
            ("scripted:constant", "missing ':'"),
        ] {
            let e = spec.parse::<JoystickSpec>().unwrap_err().to_string();
            assert!(e.contains(needle), "{spec}: {e}");
        }
    }

    #[test]
    fn opening_a_missing_csv_names_the_file() {
        let spec: JoystickSpec = "scripted:csv:/nonexistent/forces.csv".parse().unwrap();
        let e = spec.open().err().unwrap().to_string();
        assert!(e.contains("/nonexistent/forces.csv"), "{e}");
    }
}
