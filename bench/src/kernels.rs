//! The `kernels` bench group: in-process timings of the algorithmic kernels (HMM Baum-Welch per
//! iteration and the online step, case-1 plan, connector OCP at N = 50, the whole case-2 think,
//! the collision verifier per trajectory), against the reference figures the issues quote.

use crate::cli::Settings;
use crate::table::{Baseline, Row};

const GROUP: &str = "kernels";

/// CasADi/IPOPT on the connector at N = 50 on these machines (issue 5), ns.
pub const IPOPT_CONNECTOR_NS: u64 = 27_000_000;
/// The paper's connecting-trajectory time in MATLAB (section 5.3.2), ns.
pub const PAPER_THINK_NS: u64 = 3_865_700_000;
/// Target for the case-1 plan (issue 5), ns.
pub const CASE1_TARGET_NS: u64 = 100_000_000;
/// Target p99 for the case-2 think (issue 6), ns.
pub const THINK_TARGET_NS: u64 = 50_000_000;
/// Target for the HMM online step (design brief: well under a microsecond), ns.
pub const ONLINE_STEP_TARGET_NS: u64 = 1_000;

/// Runs the group and returns its rows.
pub fn run(_settings: &Settings, _progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    vec![
        Row::not_built(
            "kernels.hir.baum_welch_iter",
            GROUP,
            "HMM Baum-Welch, one iteration (N = 8, 12,000 samples)",
            "slave::hir",
        ),
        Row::not_built(
            "kernels.hir.online_step",
            GROUP,
            "HMM online step (forward + Viterbi + detector, N = 8)",
            "slave::hir",
        )
        .baseline(Baseline::Constant {
            ns: ONLINE_STEP_TARGET_NS,
            label: "1 us target".into(),
        }),
        Row::not_built(
            "kernels.planner.case1",
            GROUP,
            "planner: case-1 plan start -> goal",
            "slave::planner::plan",
        )
        .baseline(Baseline::Constant {
            ns: CASE1_TARGET_NS,
            label: "100 ms target".into(),
        }),
        Row::not_built(
            "kernels.ocp.connector_n50",
            GROUP,
            "connector OCP, N = 50 (0,0,0,2 -> 12,3,0.4,2)",
            "slave::planner::ocp",
        )
        .baseline(Baseline::Constant {
            ns: IPOPT_CONNECTOR_NS,
            label: "IPOPT 27 ms".into(),
        }),
        Row::not_built(
            "kernels.splice.think_case2",
            GROUP,
            "case-2 think (intended + 3x3 connectors + selection)",
            "slave::splice",
        )
        .baseline(Baseline::Constant {
            ns: PAPER_THINK_NS,
            label: "paper 3.87 s".into(),
        }),
        Row::not_built(
            "kernels.planner.verify",
            GROUP,
            "collision verifier, per trajectory (case 1)",
            "slave::planner::verify",
        ),
    ]
}
