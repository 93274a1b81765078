//! Command-line options the `master` and `slave` binaries share (clap), and how they turn into a
//! [`Config`]. Only binary packages depend on this crate: libraries take a `Config`, not flags.

use std::path::PathBuf;

use shared::config::{Config, ConfigError, Overrides};

/// Default iceoryx2 prefix; tests and parallel runs pass their own with `--iox-prefix`.
pub const DEFAULT_IOX_PREFIX: &str = "hsc_";

/// Options common to `master` and `slave`.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Run this many seconds, then exit 0 (default: until SIGINT/SIGTERM).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    pub duration_s: Option<f64>,
    /// Write the run summary as JSON to this file at exit.
    #[arg(long, value_name = "PATH")]
    pub summary_json: Option<PathBuf>,
    /// Constant one-way delay injected at the receiver, ms (both directions).
    #[arg(long, value_name = "MS", allow_negative_numbers = true)]
    pub delay_ms: Option<f64>,
    /// Uniform jitter half-width added to the delay, ms (both directions; never reorders).
    #[arg(long, value_name = "MS", allow_negative_numbers = true)]
    pub jitter_ms: Option<f64>,
    /// Bernoulli loss probability in [0, 1] (both directions).
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    pub loss: Option<f64>,
    /// Seed of the delay lines and scripted noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML configuration file (see `shared::config`); flags override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// iceoryx2 file prefix (the "domain"): runs with different prefixes never see each other.
    #[arg(long, value_name = "PREFIX", default_value = DEFAULT_IOX_PREFIX)]
    pub iox_prefix: String,
}

/// Why the common options are unusable.
#[derive(Debug, thiserror::Error)]
pub enum CommonArgsError {
    /// `--duration-s` is not a positive finite number.
    #[error("--duration-s: must be finite and > 0, got {0}")]
    Duration(f64),
    /// The configuration (file or overrides) is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
}

impl CommonArgs {
    /// Loads `--config` (or the defaults) and applies the flag overrides.
    pub fn load_config(&self) -> Result<Config, CommonArgsError> {
        if let Some(d) = self.duration_s {
            if !d.is_finite() || d <= 0.0 {
                return Err(CommonArgsError::Duration(d));
            }
        }
        let mut config = match &self.config {
            Some(path) => Config::load(path)?,
            None => Config::default(),
        };
        config.apply_overrides(&Overrides {
            delay_ms: self.delay_ms,
            jitter_ms: self.jitter_ms,
            loss: self.loss,
            seed: self.seed,
        })?;
        Ok(config)
    }

    /// `--duration-s` in ns, if given.
    pub fn duration_ns(&self) -> Option<u64> {
        self.duration_s.map(|s| (s * 1e9).round() as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        common: CommonArgs,
    }

    #[test]
    fn flags_parse_and_override_the_config() {
        let cli = Cli::try_parse_from([
            "x",
            "--delay-ms",
            "100",
            "--loss",
            "0.2",
            "--duration-s",
            "3",
        ])
        .unwrap();
        let c = cli.common.load_config().unwrap();
        assert_eq!(c.delay.master_to_slave.delay_ms, 100.0);
        assert_eq!(c.delay.slave_to_master.loss, 0.2);
        assert_eq!(cli.common.duration_ns(), Some(3_000_000_000));
        assert_eq!(cli.common.iox_prefix, DEFAULT_IOX_PREFIX);
    }

    #[test]
    fn bad_values_are_rejected_with_the_flag_name() {
        let cli = Cli::try_parse_from(["x", "--delay-ms", "-5"]).unwrap();
        let e = cli.common.load_config().unwrap_err().to_string();
        assert!(e.contains("--delay-ms") && e.contains("-5"), "{e}");
        let cli = Cli::try_parse_from(["x", "--loss", "1.5"]).unwrap();
        assert!(cli
            .common
            .load_config()
            .unwrap_err()
            .to_string()
            .contains("--loss"));
        let cli = Cli::try_parse_from(["x", "--duration-s", "0"]).unwrap();
        assert!(cli
            .common
            .load_config()
            .unwrap_err()
            .to_string()
            .contains("--duration-s"));
        assert!(Cli::try_parse_from(["x", "--loss", "abc"]).is_err());
    }

    #[test]
    fn missing_config_file_names_the_file() {
        let cli = Cli::try_parse_from(["x", "--config", "/nonexistent/run.toml"]).unwrap();
        let e = cli.common.load_config().unwrap_err().to_string();
        assert!(e.contains("/nonexistent/run.toml"), "{e}");
    }
}
