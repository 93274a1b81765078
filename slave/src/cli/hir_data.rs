//! Force data for `slave hir train` and `slave hir decode`: a force CSV
//! (`seq_id,t_s,f1_n,f2_n[,label]`, `hir::csv_io`) or a session recording (`.mcap`, the
//! `hsc-record` format the slave and the simulation write).
//!
//! From a recording the samples are the operator commands the slave used (`/teleop/operator`),
//! one per command sequence number (the slave records the newest command of each cycle, so a
//! command it used twice appears twice and one it never saw not at all). A sequence ends where
//! more than [`MAX_SEQ_GAP`] sequence numbers are missing (a link outage or a restart): the
//! samples on either side are not 20 ms apart. Labels come from the recording's intention truth
//! (`/hir/intention_truth`, written by the simulation's scripted operator) when every sample has
//! one.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context};
use hir::csv_io::{read_force_csv, RecordedSequence};
use hir::sectors::NO_INTENTION;
use shared::messages::INTENTION_NONE;
use shared::record::{OperatorCommandRec, Record};

/// More missing command sequence numbers than this end a sequence.
pub const MAX_SEQ_GAP: u64 = 5;

/// Reads the force sequences of `path`: a recording when its extension is `mcap`, a force CSV
/// otherwise. Errors name the file.
pub fn read_force_data(path: &Path) -> anyhow::Result<Vec<RecordedSequence>> {
    let is_mcap = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    if !is_mcap {
        return Ok(read_force_csv(path)?);
    }
    let rec = hsc_record::Recording::read(path)
        .with_context(|| format!("reading the recording {}", path.display()))?;
    let commands: Vec<OperatorCommandRec> = rec.operator_commands();
    if commands.is_empty() {
        bail!(
            "{}: the recording has no operator commands (/teleop/operator)",
            path.display()
        );
    }
    let truth: BTreeMap<u64, u32> = rec
        .iter(|r| match r {
            Record::IntentionTruth(t) => Some((t.seq, t.sector)),
            _ => None,
        })
        .collect();
    Ok(sequences_of_commands(&commands, &truth))
}

/// Splits the commands into sequences (see the module doc): one sample per sequence number in
/// sequence-number order, a new sequence after a gap of more than [`MAX_SEQ_GAP`]; labels from
/// `truth` (sector by command sequence number) when it covers every sample of the sequence.
pub fn sequences_of_commands(
    commands: &[OperatorCommandRec],
    truth: &BTreeMap<u64, u32>,
) -> Vec<RecordedSequence> {
    let mut by_seq: BTreeMap<u64, &OperatorCommandRec> = BTreeMap::new();
    for c in commands {
        if c.f1_n.is_finite() && c.f2_n.is_finite() && c.t_s.is_finite() {
            by_seq.entry(c.seq).or_insert(c);
        }
    }
    let mut out: Vec<RecordedSequence> = Vec::new();
    let mut last_seq: Option<u64> = None;
    for (&seq, c) in &by_seq {
        let new = last_seq.is_none_or(|l| seq - l > MAX_SEQ_GAP + 1);
        if new {
            out.push(RecordedSequence {
                seq_id: out.len() as u64,
                t_s: Vec::new(),
                forces_n: Vec::new(),
                labels: Some(Vec::new()),
                first_line: 0,
            });
        }
        let s = out.last_mut().expect("a sequence was just started");
        s.t_s.push(c.t_s);
        s.forces_n.push([c.f1_n, c.f2_n]);
        s.labels = s.labels.take().and_then(|mut l| {
            let sector = *truth.get(&seq)?;
            l.push(if sector == INTENTION_NONE {
                NO_INTENTION
            } else {
                sector as usize
            });
            Some(l)
        });
        last_seq = Some(seq);
    }
    for s in &mut out {
        let t0 = s.t_s.first().copied().unwrap_or(0.0);
        s.t_s.iter_mut().for_each(|t| *t -= t0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(seq: u64, f1: f64) -> OperatorCommandRec {
        OperatorCommandRec {
            t_s: 1.0 + seq as f64 * 0.02,
            seq,
            f1_n: f1,
            f2_n: 0.5,
            ..OperatorCommandRec::default()
        }
    }

    #[test]
    fn commands_split_at_gaps_deduplicate_and_keep_labels_only_when_complete() {
        // 0..=9, 9 again (used twice), a gap of 3 (kept), then a gap of 20 (new sequence).
        let mut commands: Vec<_> = (0..10).map(|k| cmd(k, k as f64)).collect();
        commands.push(cmd(9, 99.0));
        commands.extend((13..16).map(|k| cmd(k, 1.0)));
        commands.extend((36..40).map(|k| cmd(k, 2.0)));
        commands.push(OperatorCommandRec {
            f1_n: f64::NAN,
            ..cmd(50, 0.0)
        });
        let truth: BTreeMap<u64, u32> = (0..16)
            .map(|k| (k, if k < 5 { 3 } else { INTENTION_NONE }))
            .collect();
        let s = sequences_of_commands(&commands, &truth);
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].forces_n.len(), 13);
        assert_eq!(
            s[0].forces_n[9],
            [9.0, 0.5],
            "the first use of seq 9 is kept"
        );
        assert_eq!(s[0].t_s[0], 0.0);
        assert!((s[0].t_s[12] - 0.30).abs() < 1e-9);
        let labels = s[0].labels.as_ref().expect("truth covers 0..16");
        assert_eq!(labels[..6], [3, 3, 3, 3, 3, NO_INTENTION]);
        assert_eq!(s[1].forces_n.len(), 4);
        assert_eq!(s[1].labels, None, "no truth for 36..40");
        assert_eq!((s[0].seq_id, s[1].seq_id), (0, 1));
    }
}
