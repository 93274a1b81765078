//! The two-host link as the slave sees it: the link statistics of the vehicle's bridge
//! (`hsc-link`, read through [`LinkStatsReader`]), the command timeout the two-host staleness
//! policy ([`StalenessPolicy`], `[timeouts.link]`) derives from them, and the measured round
//! trip ([`LinkInput::measured_rtt_ns`]) for the session's paper-loop fallback timeout.
//!
//! Without a bridge on this host no statistics arrive and nothing changes: the timeout is the
//! configured one ([`Config::command_timeout_ns`]) and there is no measured round trip. Once a
//! bridge publishes, the timeout follows the measured one-way delay up to the policy's cap; if
//! the bridge stops publishing for `hsc_ipc::link_stats::LINK_STATS_FRESH_NS`, the configured
//! timeout applies again.

use hsc_ipc::link_stats::LinkStatsReader;
use hsc_ipc::node::{IpcError, IpcNode};
use serde::Serialize;
use shared::config::Config;
use shared::link_stats::{LinkStats, StalenessPolicy};
use shared::stats::{PercentilesMs, UsHistogram};

/// The command timeout with or without the bridge's statistics, ns: the policy's while
/// `present` holds the newest statistics, the configured `fixed_ns` otherwise.
pub fn command_timeout_ns(
    policy: &StalenessPolicy,
    fixed_ns: u64,
    present: Option<&LinkStats>,
) -> u64 {
    match present {
        Some(s) => policy.timeout_ns(s),
        None => fixed_ns,
    }
}

/// What the slave's summary says about the link (only when a bridge published).
#[derive(Debug, Clone, Serialize)]
pub struct LinkSummary {
    /// Link statistics received from the bridge.
    pub stats_received: u64,
    /// Control cycles that ran with the policy's timeout (statistics present).
    pub policy_cycles: u64,
    /// The command timeout applied in those cycles, ms.
    pub command_timeout_ms: PercentilesMs,
    /// The measured round trip at exit, ms (`None`: the bridge had stopped publishing).
    pub measured_rtt_ms: Option<f64>,
    /// The newest statistics.
    pub last: LinkStats,
}

/// The slave's view of the bridge on its host.
#[derive(Debug)]
pub struct LinkInput {
    reader: LinkStatsReader,
    policy: StalenessPolicy,
    fixed_timeout_ns: u64,
    stats_received: u64,
    policy_cycles: u64,
    timeouts: UsHistogram,
    last: Option<LinkStats>,
}

impl LinkInput {
    /// Subscribes to the link statistics through `node`, with the policy and the fixed timeout
    /// of `config`.
    pub fn open(node: &IpcNode, config: &Config) -> Result<Self, IpcError> {
        Ok(Self {
            reader: LinkStatsReader::open(node)?,
            policy: config.timeouts.link,
            fixed_timeout_ns: config.command_timeout_ns(),
            stats_received: 0,
            policy_cycles: 0,
            timeouts: UsHistogram::new(),
            last: None,
        })
    }

    /// Takes the statistics that arrived by `now_ns`; returns the newest one if any arrived
    /// (for the recording).
    pub fn poll(&mut self, now_ns: u64) -> Result<Option<LinkStats>, IpcError> {
        let newest = self.reader.poll(now_ns)?;
        if let Some(s) = newest {
            self.stats_received += 1;
            self.last = Some(s);
        }
        Ok(newest)
    }

    /// The command timeout for the control cycle at `now_ns`, ns (counted in the summary).
    pub fn command_timeout_ns(&mut self, now_ns: u64) -> u64 {
        let present = self.reader.present(now_ns);
        let t = command_timeout_ns(&self.policy, self.fixed_timeout_ns, present);
        if present.is_some() {
            self.policy_cycles += 1;
            self.timeouts.record_ns(t);
        }
        t
    }

    /// The round trip the bridge measured (median of its window), ns; `None` without a bridge
    /// on this host, before its first measurement, or once it stopped publishing.
    pub fn measured_rtt_ns(&self, now_ns: u64) -> Option<u64> {
        self.reader
            .present(now_ns)
            .and_then(LinkStats::measured_rtt_ns)
    }

    /// The summary at `now_ns`; `None` if no bridge ever published.
    pub fn summary(&self, now_ns: u64) -> Option<LinkSummary> {
        self.last.map(|last| LinkSummary {
            stats_received: self.stats_received,
            policy_cycles: self.policy_cycles,
            command_timeout_ms: self.timeouts.percentiles_ms(),
            measured_rtt_ms: self.measured_rtt_ns(now_ns).map(|ns| ns as f64 * 1e-6),
            last,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::link_stats::link_flags;

    #[test]
    fn without_statistics_the_configured_timeout_applies() {
        let p = StalenessPolicy::default();
        assert_eq!(command_timeout_ns(&p, 350_000_000, None), 350_000_000);
    }

    #[test]
    fn with_statistics_the_timeout_follows_the_measured_delay_up_to_the_cap() {
        let p = StalenessPolicy::default();
        let mut s = LinkStats {
            flags: link_flags::ESTIMATE_VALID | link_flags::PEER_PRESENT,
            rtt_p50_ns: 300_000_000,
            rx_age_p50_ns: 150_000_000,
            ..Default::default()
        };
        // 300 ms round trip, 150 ms one way: 400 ms, commands arrive 150 ms old and drive.
        assert_eq!(command_timeout_ns(&p, 250_000_000, Some(&s)), 400_000_000);
        // 600 ms one way: capped at 450 ms, every command is stale, the vehicle brakes.
        s.rx_age_p50_ns = 600_000_000;
        assert_eq!(command_timeout_ns(&p, 250_000_000, Some(&s)), 450_000_000);
        // a bridge without a clock estimate forwards nothing: the base applies.
        s.flags = link_flags::PEER_PRESENT;
        assert_eq!(command_timeout_ns(&p, 250_000_000, Some(&s)), 250_000_000);
    }
}
