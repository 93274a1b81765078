//! Force data files: `seq_id,t_s,f1_n,f2_n[,label]` (CSV with a header; columns found by name, in
//! any order, extra columns ignored) and the decoder's output `seq_id,t_s,state,sector_deg,posterior,change`.
//!
//! A `label` of `-1` marks a sample without intention (the stick released), read as
//! [`NO_INTENTION`].
//!
//! Rows of one sequence must be contiguous and strictly increasing in `t_s`. Every bad row (missing
//! column, non-numeric, NaN or infinite value, negative label) is an error with its line number.

use std::io::{Read, Write};
use std::path::Path;

use super::sectors::NO_INTENTION;
use super::HirError;

/// A force sequence with its ground-truth sector per sample, as [`write_force_csv`] writes it
/// (the synthetic operator of the `operator-model` crate generates these).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledSequence {
    /// Sequence id (0-based).
    pub seq_id: u64,
    /// Sample times from the start of the sequence (s).
    pub t_s: Vec<f64>,
    /// Forces `[f1, f2]` (N).
    pub forces_n: Vec<[f64; 2]>,
    /// True sector per sample (0 = rightmost; [`NO_INTENTION`] while the stick is released).
    pub labels: Vec<usize>,
}

/// One sequence read from a CSV file.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedSequence {
    /// The `seq_id` column value.
    pub seq_id: u64,
    /// Sample times (s).
    pub t_s: Vec<f64>,
    /// Forces `[f1, f2]` (N).
    pub forces_n: Vec<[f64; 2]>,
    /// Ground-truth sector per sample, when the file has a `label` column.
    pub labels: Option<Vec<usize>>,
    /// 1-based line number of the sequence's first row.
    pub first_line: u64,
}

impl From<LabelledSequence> for RecordedSequence {
    fn from(s: LabelledSequence) -> Self {
        Self {
            seq_id: s.seq_id,
            t_s: s.t_s,
            forces_n: s.forces_n,
            labels: Some(s.labels),
            first_line: 0,
        }
    }
}

/// Reads a force CSV file.
pub fn read_force_csv(path: impl AsRef<Path>) -> Result<Vec<RecordedSequence>, HirError> {
    let path = path.as_ref();
    let file = std::fs::File::open(path).map_err(|error| HirError::Io {
        path: path.into(),
        error,
    })?;
    read_force_csv_from(file, path)
}

/// Reads force CSV text from `reader`; `path` only names the source in errors.
pub fn read_force_csv_from(
    reader: impl Read,
    path: &Path,
) -> Result<Vec<RecordedSequence>, HirError> {
    let err = |line: u64, reason: String| HirError::Csv {
        path: path.into(),
        line,
        reason,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(reader);
    let headers = rdr
        .headers()
        .map_err(|e| err(1, format!("cannot read header: {e}")))?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let mut missing = Vec::new();
    let mut idx = [0usize; 4];
    for (slot, name) in idx.iter_mut().zip(["seq_id", "t_s", "f1_n", "f2_n"]) {
        match col(name) {
            Some(i) => *slot = i,
            None => missing.push(name),
        }
    }
    if !missing.is_empty() {
        return Err(err(
            1,
            format!(
                "header lacks column(s) {}; found {:?}",
                missing.join(", "),
                headers.iter().collect::<Vec<_>>()
            ),
        ));
    }
    let label_col = col("label");
    let mut out: Vec<RecordedSequence> = Vec::new();
    let mut record = csv::StringRecord::new();
    loop {
        let more = rdr.read_record(&mut record).map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            err(line, format!("unreadable row: {e}"))
        })?;
        if !more {
            break;
        }
        let line = record.position().map_or(0, |p| p.line());
        if record.iter().all(str::is_empty) {
            continue;
        }
        let field = |i: usize, name: &str| {
            record
                .get(i)
                .filter(|s| !s.is_empty())
                .ok_or_else(|| err(line, format!("missing value for `{name}`")))
        };
        let number = |i: usize, name: &str| -> Result<f64, HirError> {
            let s = field(i, name)?;
            let v: f64 = s
                .parse()
                .map_err(|_| err(line, format!("`{name}` = {s:?} is not a number")))?;
            if !v.is_finite() {
                return Err(err(line, format!("`{name}` = {s:?} is not finite")));
            }
            Ok(v)
        };
        let seq_s = field(idx[0], "seq_id")?;
        let seq_id: u64 = seq_s.parse().map_err(|_| {
            err(
                line,
                format!("`seq_id` = {seq_s:?} is not a non-negative integer"),
            )
        })?;
        let t_s = number(idx[1], "t_s")?;
        let f = [number(idx[2], "f1_n")?, number(idx[3], "f2_n")?];
        let label = match label_col {
            Some(i) => {
                let s = field(i, "label")?;
                if s == "-1" {
                    Some(NO_INTENTION)
                } else {
                    Some(s.parse::<usize>().map_err(|_| {
                        err(
                            line,
                            format!("`label` = {s:?} is not a non-negative integer or -1"),
                        )
                    })?)
                }
            }
            None => None,
        };
        let new_seq = out.last().is_none_or(|s| s.seq_id != seq_id);
        if new_seq {
            if let Some(prev) = out.iter().find(|s| s.seq_id == seq_id) {
                return Err(err(
                    line,
                    format!("seq_id {seq_id} appears again (it started at line {}); rows of a sequence must be contiguous", prev.first_line),
                ));
            }
            out.push(RecordedSequence {
                seq_id,
                t_s: Vec::new(),
                forces_n: Vec::new(),
                labels: label_col.map(|_| Vec::new()),
                first_line: line,
            });
        }
        let seq = out
            .last_mut()
            .ok_or_else(|| err(line, "internal: no sequence".into()))?;
        if let Some(&last) = seq.t_s.last() {
            if t_s <= last {
                return Err(err(
                    line,
                    format!("`t_s` = {t_s} does not increase (previous {last}) in seq_id {seq_id}"),
                ));
            }
        }
        seq.t_s.push(t_s);
        seq.forces_n.push(f);
        if let (Some(ls), Some(l)) = (seq.labels.as_mut(), label) {
            ls.push(l);
        }
    }
    Ok(out)
}

/// Writes generated sequences as `seq_id,t_s,f1_n,f2_n,label`.
pub fn write_force_csv(
    path: impl AsRef<Path>,
    sequences: &[LabelledSequence],
) -> Result<(), HirError> {
    let path = path.as_ref();
    let io = |error| HirError::Io {
        path: path.into(),
        error,
    };
    let mut w = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    writeln!(w, "seq_id,t_s,f1_n,f2_n,label").map_err(io)?;
    for s in sequences {
        for ((t, f), l) in s.t_s.iter().zip(&s.forces_n).zip(&s.labels) {
            if *l == NO_INTENTION {
                writeln!(w, "{},{:.6},{:.6},{:.6},-1", s.seq_id, t, f[0], f[1]).map_err(io)?;
            } else {
                writeln!(w, "{},{:.6},{:.6},{:.6},{}", s.seq_id, t, f[0], f[1], l).map_err(io)?;
            }
        }
    }
    w.flush().map_err(io)
}

/// One row of the decoder output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodedRow {
    /// Sequence id.
    pub seq_id: u64,
    /// Sample time (s).
    pub t_s: f64,
    /// Decoded state (= sector index).
    pub state: usize,
    /// Sector angle of the state (deg, left positive).
    pub sector_deg: f64,
    /// Filtered posterior of the state.
    pub posterior: f64,
    /// Whether an intention-change event fired at this sample.
    pub change: bool,
}

/// Writes decoder output as `seq_id,t_s,state,sector_deg,posterior,change` (`change` is 0 or 1).
pub fn write_decoded_csv(path: impl AsRef<Path>, rows: &[DecodedRow]) -> Result<(), HirError> {
    let path = path.as_ref();
    let io = |error| HirError::Io {
        path: path.into(),
        error,
    };
    let mut w = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    writeln!(w, "seq_id,t_s,state,sector_deg,posterior,change").map_err(io)?;
    for r in rows {
        writeln!(
            w,
            "{},{:.6},{},{:.3},{:.6},{}",
            r.seq_id,
            r.t_s,
            r.state,
            r.sector_deg,
            r.posterior,
            u8::from(r.change)
        )
        .map_err(io)?;
    }
    w.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<Vec<RecordedSequence>, HirError> {
        read_force_csv_from(text.as_bytes(), Path::new("data.csv"))
    }

    fn line_of(e: HirError) -> u64 {
        match e {
            HirError::Csv { line, .. } => line,
            other => panic!("expected a CSV error, got {other}"),
        }
    }

    #[test]
    fn label_column_is_optional_and_columns_may_be_reordered() {
        let s = read("f2_n,f1_n,t_s,seq_id,extra\n1.5,10,0.00,4,x\n-1.5,9,0.02,4,y\n").unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].seq_id, 4);
        assert_eq!(s[0].labels, None);
        assert_eq!(s[0].forces_n, vec![[10.0, 1.5], [9.0, -1.5]]);
    }

    #[test]
    fn bad_rows_are_reported_with_their_line_number() {
        let head = "seq_id,t_s,f1_n,f2_n,label\n0,0.00,10,1,3\n";
        assert_eq!(
            line_of(read(&format!("{head}0,0.02,abc,1,3\n")).unwrap_err()),
            3
        );
        assert_eq!(
            line_of(read(&format!("{head}0,0.02,NaN,1,3\n")).unwrap_err()),
            3
        );
        assert_eq!(line_of(read(&format!("{head}0,0.02,10\n")).unwrap_err()), 3);
        assert_eq!(
            line_of(read(&format!("{head}0,0.02,10,1,-2\n")).unwrap_err()),
            3
        );
        assert_eq!(
            line_of(read(&format!("{head}0,0.00,10,1,3\n")).unwrap_err()),
            3,
            "t_s must increase"
        );
        assert_eq!(
            line_of(read(&format!("{head}1,0.00,10,1,3\n0,0.04,10,1,3\n")).unwrap_err()),
            4
        );
        assert_eq!(line_of(read("seq_id,t_s,f1_n\n0,0,1\n").unwrap_err()), 1);
        let e = read("seq_id,t_s,f1_n\n").unwrap_err().to_string();
        assert!(e.contains("data.csv:1") && e.contains("f2_n"), "{e}");
    }
}
