//! Scripted hand-force profiles of the joystick emulator: constant, sine, steps, or a CSV
//! table `t,f1,f2` (seconds, newtons) interpolated linearly and held after its last row.

use std::path::Path;

/// A force profile `t -> (f1_n, f2_n)`.
#[derive(Debug, Clone, PartialEq)]
pub enum ForceProfile {
    /// Constant forces.
    Constant {
        /// Axis 1, N.
        f1_n: f64,
        /// Axis 2, N.
        f2_n: f64,
    },
    /// `f = a sin(2 pi freq t)` on both axes.
    Sine {
        /// Axis 1 amplitude, N.
        a1_n: f64,
        /// Axis 2 amplitude, N.
        a2_n: f64,
        /// Frequency, Hz.
        freq_hz: f64,
    },
    /// Rows `(t_s, f1_n, f2_n)`, strictly increasing `t_s`; linear between rows, held outside.
    Table(Vec<(f64, f64, f64)>),
}

/// Why a profile could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The CSV file could not be read.
    #[error("{path}: cannot read force CSV: {source}")]
    Io {
        /// File.
        path: String,
        /// OS error.
        source: std::io::Error,
    },
    /// A CSV field is not a finite number.
    #[error("{path}:{line}: field `{field}` = `{value}` is not a finite number")]
    BadNumber {
        /// File.
        path: String,
        /// 1-based line.
        line: usize,
        /// Column name.
        field: &'static str,
        /// The text.
        value: String,
    },
    /// A CSV row has the wrong number of fields.
    #[error("{path}:{line}: expected 3 fields t,f1,f2, found {found}")]
    FieldCount {
        /// File.
        path: String,
        /// 1-based line.
        line: usize,
        /// Fields found.
        found: usize,
    },
    /// Times do not strictly increase.
    #[error("{path}:{line}: t = {t_s} s does not increase over the previous row")]
    NotIncreasing {
        /// File.
        path: String,
        /// 1-based line.
        line: usize,
        /// The time.
        t_s: f64,
    },
    /// The table has no rows.
    #[error("{path}: no data rows")]
    Empty {
        /// File.
        path: String,
    },
    /// A `--profile` spec could not be parsed.
    #[error("profile `{spec}`: {reason}")]
    BadSpec {
        /// The spec as given.
        spec: String,
        /// What is wrong.
        reason: &'static str,
    },
}

impl ForceProfile {
    /// Forces at `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64) {
        match self {
            ForceProfile::Constant { f1_n, f2_n } => (*f1_n, *f2_n),
            ForceProfile::Sine {
                a1_n,
                a2_n,
                freq_hz,
            } => {
                let s = (std::f64::consts::TAU * freq_hz * t_s).sin();
                (a1_n * s, a2_n * s)
            }
            ForceProfile::Table(rows) => table_at(rows, t_s),
        }
    }

    /// Parses `constant:F1,F2`, `sine:A1,A2,FREQ_HZ` or `csv:PATH`.
    pub fn parse(spec: &str) -> Result<Self, ProfileError> {
        let bad = |reason| ProfileError::BadSpec {
            spec: spec.to_string(),
            reason,
        };
        let (kind, rest) = spec
            .split_once(':')
            .ok_or_else(|| bad("expected constant:F1,F2, sine:A1,A2,HZ or csv:PATH"))?;
        let numbers = |n: usize| -> Result<Vec<f64>, ProfileError> {
            let v: Vec<f64> = rest
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| bad("numbers expected after the colon"))?;
            if v.len() != n || v.iter().any(|x| !x.is_finite()) {
                return Err(bad("wrong count of finite numbers"));
            }
            Ok(v)
        };
        match kind {
            "constant" => {
                let v = numbers(2)?;
                Ok(ForceProfile::Constant {
                    f1_n: v[0],
                    f2_n: v[1],
                })
            }
            "sine" => {
                let v = numbers(3)?;
                Ok(ForceProfile::Sine {
                    a1_n: v[0],
                    a2_n: v[1],
                    freq_hz: v[2],
                })
            }
            "csv" => Self::from_csv_file(Path::new(rest)),
            _ => Err(bad("unknown profile kind")),
        }
    }

    /// Reads a CSV `t,f1,f2` (an optional non-numeric header line is skipped).
    pub fn from_csv_file(path: &Path) -> Result<Self, ProfileError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: name.clone(),
            source,
        })?;
        Self::from_csv_str(&text, &name)
    }

    /// Parses CSV text; `name` is used in errors.
    pub fn from_csv_str(text: &str, name: &str) -> Result<Self, ProfileError> {
        const FIELDS: [&str; 3] = ["t", "f1", "f2"];
        let mut rows: Vec<(f64, f64, f64)> = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line_no = i + 1;
            let trimmed = line.trim();
            if trimmed.is_empty() || trimmed.starts_with('#') {
                continue;
            }
            let parts: Vec<&str> = trimmed.split(',').map(str::trim).collect();
            if parts.len() != 3 {
                return Err(ProfileError::FieldCount {
                    path: name.to_string(),
                    line: line_no,
                    found: parts.len(),
                });
            }
            if rows.is_empty() && parts[0].parse::<f64>().is_err() {
                continue; // header
            }
            let mut v = [0.0; 3];
            for (k, p) in parts.iter().enumerate() {
                v[k] = p
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| ProfileError::BadNumber {
                        path: name.to_string(),
                        line: line_no,
                        field: FIELDS[k],
                        value: (*p).to_string(),
                    })?;
            }
            if let Some(&(t_prev, _, _)) = rows.last() {
                if v[0] <= t_prev {
                    return Err(ProfileError::NotIncreasing {
                        path: name.to_string(),
                        line: line_no,
                        t_s: v[0],
                    });
                }
            }
            rows.push((v[0], v[1], v[2]));
        }
        if rows.is_empty() {
            return Err(ProfileError::Empty {
                path: name.to_string(),
            });
        }
        Ok(ForceProfile::Table(rows))
    }
}

fn table_at(rows: &[(f64, f64, f64)], t_s: f64) -> (f64, f64) {
    let Some(&(t0, f10, f20)) = rows.first() else {
        return (0.0, 0.0);
    };
    if t_s <= t0 {
        return (f10, f20);
    }
    let i = rows.partition_point(|r| r.0 <= t_s);
    if i >= rows.len() {
        let &(_, f1, f2) = rows.last().unwrap_or(&rows[0]);
        return (f1, f2);
    }
    let (ta, a1, a2) = rows[i - 1];
    let (tb, b1, b2) = rows[i];
    let w = (t_s - ta) / (tb - ta);
    (a1 + w * (b1 - a1), a2 + w * (b2 - a2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_interpolates_and_holds() {
        let p = ForceProfile::from_csv_str("t,f1,f2\n0,0,0\n1,10,-10\n", "mem").unwrap();
        assert_eq!(p.at(-1.0), (0.0, 0.0));
        assert_eq!(p.at(0.5), (5.0, -5.0));
        assert_eq!(p.at(3.0), (10.0, -10.0));
    }

    #[test]
    fn bad_csv_names_file_line_and_field() {
        let e = ForceProfile::from_csv_str("0,0,0\n1,x,0\n", "f.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.csv:2: field `f1` = `x` is not a finite number"
        );
        let e = ForceProfile::from_csv_str("0,0,0\n0,1,1\n", "f.csv").unwrap_err();
        assert!(matches!(e, ProfileError::NotIncreasing { line: 2, .. }));
        let e = ForceProfile::from_csv_str("0,0\n", "f.csv").unwrap_err();
        assert!(matches!(e, ProfileError::FieldCount { found: 2, .. }));
        assert!(ForceProfile::from_csv_str("t,f1,f2\n", "f.csv").is_err());
    }

    #[test]
    fn specs_parse_and_reject() {
        assert_eq!(
            ForceProfile::parse("constant:3,-1").unwrap(),
            ForceProfile::Constant {
                f1_n: 3.0,
                f2_n: -1.0
            }
        );
        let s = ForceProfile::parse("sine:2,1,0.25").unwrap();
        let (f1, _) = s.at(1.0);
        assert!((f1 - 2.0).abs() < 1e-9);
        assert!(ForceProfile::parse("constant:1").is_err());
        assert!(ForceProfile::parse("ramp:1,2").is_err());
        assert!(ForceProfile::parse("constant:nan,1").is_err());
    }
}
