//! The result table: one row per measured (or missing) quantity, ratios against the baselines
//! measured in the same run, rendered as aligned text for the terminal and as Markdown for
//! `BENCHMARKS.md`.

use serde::Serialize;

use crate::stats::{format_ns, Summary};

/// What became of one row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Outcome {
    /// A distribution was measured.
    Measured(Summary),
    /// The piece the row measures has not been built (merged) yet; the text names it.
    NotBuilt(String),
    /// The row cannot run on this machine (e.g. `cyclictest` missing); the text says why.
    Unavailable(String),
    /// The row ran and failed; the text is the error.
    Failed(String),
}

/// What a row is compared with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Baseline {
    /// No comparison.
    None,
    /// This row is a baseline for others.
    IsBaseline,
    /// Compare with the row of this id (same run).
    Row(String),
    /// Compare with a constant (e.g. the injected delay), ns.
    Constant {
        /// The constant, ns.
        ns: u64,
        /// What the constant is, for the table.
        label: String,
    },
}

/// One line of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// Stable id (`ipc.bare.busy`), used by [`Baseline::Row`] and the JSON output.
    pub id: String,
    /// The bench group the row belongs to (`ipc`, `delay`, `loop`, `kernels`, `e2e`).
    pub group: String,
    /// Human-readable row name.
    pub name: String,
    /// The measurement or why there is none.
    pub outcome: Outcome,
    /// The baseline the ratio is computed against.
    pub baseline: Baseline,
    /// Free-text detail (settings, scheduler granted, errors against injected values, ...).
    pub note: String,
}

impl Row {
    /// A measured row.
    pub fn measured(id: &str, group: &str, name: impl Into<String>, summary: Summary) -> Self {
        Self {
            id: id.to_string(),
            group: group.to_string(),
            name: name.into(),
            outcome: Outcome::Measured(summary),
            baseline: Baseline::None,
            note: String::new(),
        }
    }

    /// A row with a non-measured outcome.
    pub fn with_outcome(id: &str, group: &str, name: impl Into<String>, outcome: Outcome) -> Self {
        Self {
            id: id.to_string(),
            group: group.to_string(),
            name: name.into(),
            outcome,
            baseline: Baseline::None,
            note: String::new(),
        }
    }

    /// A row whose piece is not built yet; `what` names the missing piece.
    pub fn not_built(id: &str, group: &str, name: impl Into<String>, what: &str) -> Self {
        Self::with_outcome(id, group, name, Outcome::NotBuilt(what.to_string()))
    }

    /// Sets the baseline.
    pub fn baseline(mut self, baseline: Baseline) -> Self {
        self.baseline = baseline;
        self
    }

    /// Compares with the row `id`.
    pub fn vs(self, id: &str) -> Self {
        self.baseline(Baseline::Row(id.to_string()))
    }

    /// Marks the row as a baseline.
    pub fn as_baseline(self) -> Self {
        self.baseline(Baseline::IsBaseline)
    }

    /// Sets the note.
    pub fn note(mut self, note: impl Into<String>) -> Self {
        self.note = note.into();
        self
    }

    /// The measured summary, if any.
    pub fn summary(&self) -> Option<&Summary> {
        match &self.outcome {
            Outcome::Measured(s) => Some(s),
            _ => None,
        }
    }
}

/// The ratio text of `row` against its baseline among `rows`: `p50 x2.10, p99 x1.80`, `baseline`,
/// or `-` when either side is missing.
pub fn ratio_text(row: &Row, rows: &[Row]) -> String {
    let Some(s) = row.summary() else {
        return "-".to_string();
    };
    let (base_p50, base_p99, label) = match &row.baseline {
        Baseline::None => return "-".to_string(),
        Baseline::IsBaseline => return "baseline".to_string(),
        Baseline::Row(id) => match rows.iter().find(|r| &r.id == id).and_then(Row::summary) {
            Some(b) => (b.p50_ns, b.p99_ns, id.clone()),
            None => return format!("- ({id} missing)"),
        },
        Baseline::Constant { ns, label } => (*ns, *ns, label.clone()),
    };
    if base_p50 == 0 && base_p99 == 0 {
        return format!("- ({label} is 0)");
    }
    format!(
        "{} / {} vs {label}",
        ratio(s.p50_ns, base_p50),
        ratio(s.p99_ns, base_p99)
    )
}

fn ratio(value: u64, base: u64) -> String {
    if base == 0 {
        return "-".to_string();
    }
    let r = value as f64 / base as f64;
    if r >= 100.0 {
        format!("x{r:.0}")
    } else if r >= 10.0 {
        format!("x{r:.1}")
    } else if r >= 0.1 {
        format!("x{r:.2}")
    } else {
        format!("x{r:.4}")
    }
}

const HEADERS: [&str; 9] = [
    "group",
    "row",
    "n",
    "p50",
    "p99",
    "p99.9",
    "max",
    "ratio p50 / p99",
    "note",
];

fn cells(row: &Row, rows: &[Row]) -> [String; 9] {
    let na = |why: String| {
        (
            "-".to_string(),
            "n/a".to_string(),
            "-".to_string(),
            "-".to_string(),
            "-".to_string(),
            why,
        )
    };
    let (n, p50, p99, p999, max, status) = match &row.outcome {
        Outcome::Measured(s) => (
            s.count.to_string(),
            format_ns(s.p50_ns),
            format_ns(s.p99_ns),
            format_ns(s.p999_ns),
            format_ns(s.max_ns),
            String::new(),
        ),
        Outcome::NotBuilt(what) => na(format!("n/a (not built: {what})")),
        Outcome::Unavailable(why) => na(format!("n/a ({why})")),
        Outcome::Failed(err) => na(format!("FAILED: {err}")),
    };
    let note = match (status.is_empty(), row.note.is_empty()) {
        (true, _) => row.note.clone(),
        (false, true) => status,
        (false, false) => format!("{status}; {}", row.note),
    };
    [
        row.group.clone(),
        row.name.clone(),
        n,
        p50,
        p99,
        p999,
        max,
        ratio_text(row, rows),
        note,
    ]
}

/// Renders the rows as an aligned plain-text table.
pub fn render_text(rows: &[Row]) -> String {
    let all: Vec<[String; 9]> = rows.iter().map(|r| cells(r, rows)).collect();
    let mut widths = HEADERS.map(str::len);
    for c in &all {
        for (w, cell) in widths.iter_mut().zip(c.iter()) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let mut out = String::new();
    let line = |cells: &[String], out: &mut String| {
        let mut s = String::new();
        for (i, (cell, w)) in cells.iter().zip(widths.iter()).enumerate() {
            if i > 0 {
                s.push_str("  ");
            }
            // numbers right-aligned, text left-aligned
            if (2..=6).contains(&i) {
                s.push_str(&format!("{cell:>w$}"));
            } else {
                s.push_str(&format!("{cell:<w$}"));
            }
        }
        out.push_str(s.trim_end());
        out.push('\n');
    };
    line(&HEADERS.map(String::from), &mut out);
    let total: usize = widths.iter().sum::<usize>() + 2 * (widths.len() - 1);
    out.push_str(&"-".repeat(total.min(200)));
    out.push('\n');
    for c in &all {
        line(c, &mut out);
    }
    out
}

/// Renders the rows as a GitHub Markdown table.
pub fn render_markdown(rows: &[Row]) -> String {
    let mut out = String::new();
    out.push_str(&format!("| {} |\n", HEADERS.join(" | ")));
    out.push_str(&format!("|{}\n", "---|".repeat(HEADERS.len())));
    for r in rows {
        let c = cells(r, rows).map(|s| s.replace('|', "\\|"));
        out.push_str(&format!("| {} |\n", c.join(" | ")));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(p50: u64, p99: u64) -> Summary {
        Summary {
            count: 10,
            p50_ns: p50,
            p99_ns: p99,
            p999_ns: p99,
            max_ns: p99,
        }
    }

    #[test]
    fn ratio_against_a_row_of_the_same_run() {
        let rows = vec![
            Row::measured("a", "ipc", "bare", s(1_000, 2_000)).as_baseline(),
            Row::measured("b", "ipc", "project", s(2_100, 3_000)).vs("a"),
        ];
        assert_eq!(ratio_text(&rows[0], &rows), "baseline");
        assert_eq!(ratio_text(&rows[1], &rows), "x2.10 / x1.50 vs a");
    }

    #[test]
    fn ratio_against_a_missing_or_unmeasured_baseline_is_a_dash() {
        let rows = vec![
            Row::not_built("a", "ipc", "bare", "foundation"),
            Row::measured("b", "ipc", "project", s(2_000, 3_000)).vs("a"),
            Row::measured("c", "ipc", "other", s(2_000, 3_000)).vs("zzz"),
        ];
        assert_eq!(ratio_text(&rows[1], &rows), "- (a missing)");
        assert_eq!(ratio_text(&rows[2], &rows), "- (zzz missing)");
        assert_eq!(ratio_text(&rows[0], &rows), "-");
    }

    #[test]
    fn ratio_against_a_constant() {
        let row = Row::measured("d", "delay", "100 ms", s(100_500_000, 101_000_000)).baseline(
            Baseline::Constant {
                ns: 100_000_000,
                label: "injected".into(),
            },
        );
        assert_eq!(ratio_text(&row, &[]), "x1.00 / x1.01 vs injected");
    }

    #[test]
    fn not_built_rows_print_as_na_and_every_row_has_a_line() {
        let rows = vec![
            Row::measured("a", "ipc", "bare", s(1_000, 2_000)).as_baseline(),
            Row::not_built("k", "kernels", "Baum-Welch", "slave::hir"),
            Row::with_outcome(
                "c",
                "loop",
                "cyclictest",
                Outcome::Unavailable("cyclictest not installed".into()),
            ),
            Row::with_outcome("f", "e2e", "x", Outcome::Failed("boom".into())),
        ];
        let text = render_text(&rows);
        assert_eq!(text.lines().count(), 2 + rows.len(), "{text}");
        assert!(text.contains("n/a (not built: slave::hir)"), "{text}");
        assert!(text.contains("n/a (cyclictest not installed)"), "{text}");
        assert!(text.contains("FAILED: boom"), "{text}");
        let md = render_markdown(&rows);
        assert_eq!(md.lines().count(), 2 + rows.len(), "{md}");
        assert!(
            md.contains(
                "| kernels | Baum-Welch | - | n/a | - | - | - | - | n/a (not built: slave::hir) |"
            ),
            "{md}"
        );
    }

    #[test]
    fn markdown_escapes_pipes() {
        let rows = vec![Row::measured("a", "ipc", "a|b", s(1, 1)).note("x|y")];
        let md = render_markdown(&rows);
        assert!(md.contains("a\\|b") && md.contains("x\\|y"), "{md}");
    }
}
