//! Scripted force sources: a constant force, a list of steps, a sine, or a CSV of `t,f1,f2`
//! rows (linear interpolation, last row held). Time starts at the first [`ForceSource::read`].
//! Profiles are validated when built (finite values, increasing times), so reading never fails
//! and never allocates.

use std::path::{Path, PathBuf};

use crate::force_source::{status, ForceReading, ForceSource, HapticCue};

/// One sample of a steps or CSV profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForcePoint {
    /// Time since the start of the profile, s.
    pub t_s: f64,
    /// Axis 1 force, N.
    pub f1_n: f64,
    /// Axis 2 force, N.
    pub f2_n: f64,
}

/// A scripted force profile.
#[derive(Debug, Clone, PartialEq)]
pub enum ForceProfile {
    /// The same force forever.
    Constant {
        /// Axis 1, N.
        f1_n: f64,
        /// Axis 2, N.
        f2_n: f64,
    },
    /// Piecewise constant: each point holds from its time until the next (zero before the first).
    Steps(Vec<ForcePoint>),
    /// f = amplitude x sin(2 pi freq t) per axis.
    Sine {
        /// Axis 1 amplitude, N.
        amp1_n: f64,
        /// Axis 2 amplitude, N.
        amp2_n: f64,
        /// Frequency, Hz.
        freq_hz: f64,
    },
    /// Linear interpolation between rows (first row held before it, last row after it).
    Table(Vec<ForcePoint>),
}

/// Why a profile is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// A value is not finite.
    #[error("{what}: force and time values must be finite, got {value}")]
    NonFinite {
        /// Which value (e.g. `step 2 f1`).
        what: String,
        /// The value.
        value: f64,
    },
    /// Times are not strictly increasing or negative.
    #[error("{what}: times must be >= 0 and strictly increasing, got {t_s} after {prev_s}")]
    Time {
        /// Which point.
        what: String,
        /// Its time, s.
        t_s: f64,
        /// The previous time, s.
        prev_s: f64,
    },
    /// No points.
    #[error("the profile has no points")]
    Empty,
    /// Frequency not positive.
    #[error("sine frequency must be finite and > 0 Hz, got {0}")]
    Frequency(f64),
}

/// Why a CSV profile file is unusable.
#[derive(Debug, thiserror::Error)]
pub enum CsvProfileError {
    /// Unreadable file.
    #[error("cannot read force CSV {path}: {source}")]
    Read {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A row is malformed.
    #[error("{path}:{line}: {field}: {message}")]
    Row {
        /// File.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// Column name (`t`, `f1`, `f2`) or `row`.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The rows do not form a valid profile.
    #[error("{path}: {source}")]
    Profile {
        /// File.
        path: PathBuf,
        /// Cause.
        source: ProfileError,
    },
}

impl ForceProfile {
    /// Checks finiteness and time ordering.
    pub fn validate(&self) -> Result<(), ProfileError> {
        let finite = |what: String, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(ProfileError::NonFinite { what, value: v })
            }
        };
        match self {
            ForceProfile::Constant { f1_n, f2_n } => {
                finite("f1".into(), *f1_n)?;
                finite("f2".into(), *f2_n)
            }
            ForceProfile::Sine {
                amp1_n,
                amp2_n,
                freq_hz,
            } => {
                finite("amplitude 1".into(), *amp1_n)?;
                finite("amplitude 2".into(), *amp2_n)?;
                if !freq_hz.is_finite() || *freq_hz <= 0.0 {
                    return Err(ProfileError::Frequency(*freq_hz));
                }
                Ok(())
            }
            ForceProfile::Steps(points) | ForceProfile::Table(points) => {
                if points.is_empty() {
                    return Err(ProfileError::Empty);
                }
                let mut prev = f64::NEG_INFINITY;
                for (i, p) in points.iter().enumerate() {
                    finite(format!("point {i} t"), p.t_s)?;
                    finite(format!("point {i} f1"), p.f1_n)?;
                    finite(format!("point {i} f2"), p.f2_n)?;
                    if p.t_s < 0.0 || p.t_s <= prev {
                        return Err(ProfileError::Time {
                            what: format!("point {i}"),
                            t_s: p.t_s,
                            prev_s: prev,
                        });
                    }
                    prev = p.t_s;
                }
                Ok(())
            }
        }
    }

    /// Force (f1, f2) at `t_s` seconds after the start.
    pub fn force_at(&self, t_s: f64) -> (f64, f64) {
        match self {
            ForceProfile::Constant { f1_n, f2_n } => (*f1_n, *f2_n),
            ForceProfile::Sine {
                amp1_n,
                amp2_n,
                freq_hz,
            } => {
                let s = (2.0 * std::f64::consts::PI * freq_hz * t_s).sin();
                (amp1_n * s, amp2_n * s)
            }
            ForceProfile::Steps(points) => {
                let i = points.partition_point(|p| p.t_s <= t_s);
                match i {
                    0 => (0.0, 0.0),
                    i => (points[i - 1].f1_n, points[i - 1].f2_n),
                }
            }
            ForceProfile::Table(points) => {
                let i = points.partition_point(|p| p.t_s <= t_s);
                if i == 0 {
                    let p = points[0];
                    return (p.f1_n, p.f2_n);
                }
                if i >= points.len() {
                    let p = points[points.len() - 1];
                    return (p.f1_n, p.f2_n);
                }
                let (a, b) = (points[i - 1], points[i]);
                let w = (t_s - a.t_s) / (b.t_s - a.t_s);
                (
                    a.f1_n + w * (b.f1_n - a.f1_n),
                    a.f2_n + w * (b.f2_n - a.f2_n),
                )
            }
        }
    }

    /// Reads a CSV of `t,f1,f2` rows (seconds, newtons); an optional header line whose first
    /// field is not a number is skipped, blank lines and `#` comments are ignored.
    pub fn from_csv(path: &Path) -> Result<Self, CsvProfileError> {
        let text = std::fs::read_to_string(path).map_err(|source| CsvProfileError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_csv(&text, path)
    }

    /// Parses CSV text (see [`ForceProfile::from_csv`]); `path` is used in messages only.
    pub fn parse_csv(text: &str, path: &Path) -> Result<Self, CsvProfileError> {
        let mut points = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let cols: Vec<&str> = line.split(',').map(str::trim).collect();
            let row_err = |field: &'static str, message: String| CsvProfileError::Row {
                path: path.to_path_buf(),
                line: i + 1,
                field,
                message,
            };
            if points.is_empty()
                && cols[0].parse::<f64>().is_err()
                && cols[0].starts_with(|c: char| c.is_ascii_alphabetic())
            {
                continue; // header
            }
            if cols.len() != 3 {
                return Err(row_err(
                    "row",
                    format!("expected 3 columns t,f1,f2, got {}", cols.len()),
                ));
            }
            let mut vals = [0.0; 3];
            for (k, name) in ["t", "f1", "f2"].into_iter().enumerate() {
                let v: f64 = cols[k]
                    .parse()
                    .map_err(|_| row_err(name, format!("not a number: {:?}", cols[k])))?;
                if !v.is_finite() {
                    return Err(row_err(name, format!("must be finite, got {v}")));
                }
                vals[k] = v;
            }
            points.push(ForcePoint {
                t_s: vals[0],
                f1_n: vals[1],
                f2_n: vals[2],
            });
        }
        let p = ForceProfile::Table(points);
        p.validate().map_err(|source| CsvProfileError::Profile {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(p)
    }
}

/// A [`ForceSource`] that plays a [`ForceProfile`] and records the cues it is given.
#[derive(Debug, Clone)]
pub struct ScriptedSource {
    profile: ForceProfile,
    t0_ns: Option<u64>,
    last_cue: HapticCue,
    cues: u64,
}

impl ScriptedSource {
    /// A source for a validated profile.
    pub fn new(profile: ForceProfile) -> Result<Self, ProfileError> {
        profile.validate()?;
        Ok(Self {
            profile,
            t0_ns: None,
            last_cue: HapticCue::default(),
            cues: 0,
        })
    }

    /// The last cue received.
    pub fn last_cue(&self) -> HapticCue {
        self.last_cue
    }

    /// Number of cues received.
    pub fn cues_received(&self) -> u64 {
        self.cues
    }
}

impl ForceSource for ScriptedSource {
    fn read(&mut self, now_ns: u64) -> ForceReading {
        let t0 = *self.t0_ns.get_or_insert(now_ns);
        let t_s = now_ns.saturating_sub(t0) as f64 * 1e-9;
        let (f1_n, f2_n) = self.profile.force_at(t_s);
        ForceReading {
            f1_n,
            f2_n,
            stamp_ns: now_ns,
            status: status::OK,
        }
    }

    fn send_cue(&mut self, cue: HapticCue, _now_ns: u64) {
        self.last_cue = cue;
        self.cues += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[(f64, f64, f64)]) -> Vec<ForcePoint> {
        v.iter()
            .map(|&(t_s, f1_n, f2_n)| ForcePoint { t_s, f1_n, f2_n })
            .collect()
    }

    #[test]
    fn constant_and_sine() {
        let c = ForceProfile::Constant {
            f1_n: 3.0,
            f2_n: -1.0,
        };
        assert_eq!(c.force_at(123.0), (3.0, -1.0));
        let s = ForceProfile::Sine {
            amp1_n: 10.0,
            amp2_n: 5.0,
            freq_hz: 0.5,
        };
        let (a, b) = s.force_at(0.5);
        assert!((a - 10.0).abs() < 1e-9 && (b - 5.0).abs() < 1e-9);
        assert!(s.force_at(1.0).0.abs() < 1e-9);
    }

    #[test]
    fn steps_hold_and_table_interpolates() {
        let st = ForceProfile::Steps(pts(&[(1.0, 10.0, 0.0), (2.0, 0.0, 5.0)]));
        assert_eq!(st.force_at(0.5), (0.0, 0.0));
        assert_eq!(st.force_at(1.0), (10.0, 0.0));
        assert_eq!(st.force_at(1.99), (10.0, 0.0));
        assert_eq!(st.force_at(9.0), (0.0, 5.0));
        let tb = ForceProfile::Table(pts(&[(0.0, 0.0, 0.0), (2.0, 10.0, -4.0)]));
        assert_eq!(tb.force_at(1.0), (5.0, -2.0));
        assert_eq!(tb.force_at(5.0), (10.0, -4.0));
    }

    #[test]
    fn invalid_profiles_are_rejected() {
        assert!(matches!(
            ForceProfile::Constant {
                f1_n: f64::NAN,
                f2_n: 0.0
            }
            .validate(),
            Err(ProfileError::NonFinite { .. })
        ));
        assert!(matches!(
            ForceProfile::Steps(pts(&[(1.0, 0.0, 0.0), (1.0, 1.0, 0.0)])).validate(),
            Err(ProfileError::Time { .. })
        ));
        assert_eq!(
            ForceProfile::Steps(vec![]).validate(),
            Err(ProfileError::Empty)
        );
        assert_eq!(
            ForceProfile::Sine {
                amp1_n: 1.0,
                amp2_n: 1.0,
                freq_hz: 0.0
            }
            .validate(),
            Err(ProfileError::Frequency(0.0))
        );
    }

    #[test]
    fn csv_parses_with_header_and_reports_file_line_field() {
        let p =
            ForceProfile::parse_csv("t,f1,f2\n0,1,2\n# comment\n1.0, 3, 4\n", Path::new("f.csv"))
                .unwrap();
        assert_eq!(
            p,
            ForceProfile::Table(pts(&[(0.0, 1.0, 2.0), (1.0, 3.0, 4.0)]))
        );
        let e = ForceProfile::parse_csv("t,f1,f2\n0,1,2\n1,x,2\n", Path::new("f.csv")).unwrap_err();
        assert_eq!(e.to_string(), "f.csv:3: f1: not a number: \"x\"");
        let e = ForceProfile::parse_csv("0,1,NaN\n", Path::new("f.csv")).unwrap_err();
        assert!(
            e.to_string().starts_with("f.csv:1: f2: must be finite"),
            "{e}"
        );
        let e = ForceProfile::parse_csv("0,1\n", Path::new("f.csv")).unwrap_err();
        assert!(e.to_string().starts_with("f.csv:1: row:"), "{e}");
        let e = ForceProfile::parse_csv("1,0,0\n0,0,0\n", Path::new("f.csv")).unwrap_err();
        assert!(e.to_string().contains("strictly increasing"), "{e}");
    }

    #[test]
    fn scripted_source_starts_at_first_read_and_records_cues() {
        let mut s = ScriptedSource::new(ForceProfile::Steps(pts(&[
            (0.0, 1.0, 0.0),
            (1.0, 2.0, 0.0),
        ])))
        .unwrap();
        assert_eq!(s.read(5_000_000_000).f1_n, 1.0);
        assert_eq!(s.read(6_000_000_000).f1_n, 2.0);
        s.send_cue(HapticCue { p1: 0.3, p2: 0.0 }, 0);
        assert_eq!((s.last_cue().p1, s.cues_received()), (0.3, 1));
    }
}
