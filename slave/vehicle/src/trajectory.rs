//! Time-stamped trajectories: the common currency of the planner, splicer, think worker,
//! tracking controller and recordings.
//!
//! A [`Trajectory`] is a sequence of [`TrajectorySample`]s (`shared::state`) with strictly
//! increasing time. The control `(a, omega)` of sample k is the one applied from `t_k` to
//! `t_{k+1}` (zero-order hold); the last sample's control is informative only. CSV columns:
//! `t_s,x_m,y_m,theta_rad,v_mps,phi_rad,a_mps2,omega_radps`.

use std::io::Write;
use std::path::Path;

use shared::state::{FullState, TrajectorySample};

use crate::bicycle::rk4_step;

/// CSV header of trajectory files.
pub const CSV_HEADER: &str = "t_s,x_m,y_m,theta_rad,v_mps,phi_rad,a_mps2,omega_radps";

/// The sample at `t_s` (at or after `from.t_s`) that `from` reaches by holding its control
/// `(a, omega)`, the zero-order hold of a [`Trajectory`]: RK4 in equal steps of at most
/// `max_step_s`. The control is kept; `t_s` at or before `from.t_s` gives `from`'s state.
///
/// ```
/// use shared::state::{FullState, TrajectorySample};
/// use vehicle_model::trajectory::advance_held;
///
/// let mut state = FullState::at_rest(0.0, 0.0, 0.0);
/// state.a_mps2 = 1.0; // accelerate straight ahead
/// let from = TrajectorySample { t_s: 1.0, state };
/// let later = advance_held(&from, 3.0, 2.7, 0.05);
/// assert_eq!(later.t_s, 3.0);
/// assert!((later.state.v_mps - 2.0).abs() < 1e-9 && (later.state.x_m - 2.0).abs() < 1e-9);
/// ```
pub fn advance_held(
    from: &TrajectorySample,
    t_s: f64,
    wheelbase_m: f64,
    max_step_s: f64,
) -> TrajectorySample {
    let u = [from.state.a_mps2, from.state.omega_radps];
    let mut x = from.state.model_state();
    let span = (t_s - from.t_s).max(0.0);
    if span > 0.0 {
        let steps = (span / max_step_s.max(1e-6)).ceil().max(1.0) as usize;
        for _ in 0..steps {
            x = rk4_step(&x, &u, wheelbase_m, span / steps as f64);
        }
    }
    TrajectorySample {
        t_s,
        state: FullState::from_model(x, u),
    }
}

/// A time-stamped trajectory.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Trajectory {
    /// Samples, strictly increasing in `t_s`.
    pub samples: Vec<TrajectorySample>,
}

impl Trajectory {
    /// Time of the first sample, s (0 when empty).
    pub fn start_time_s(&self) -> f64 {
        self.samples.first().map_or(0.0, |s| s.t_s)
    }

    /// Time of the last sample, s (0 when empty).
    pub fn end_time_s(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t_s)
    }

    /// Duration from first to last sample, s.
    pub fn duration_s(&self) -> f64 {
        self.end_time_s() - self.start_time_s()
    }

    /// Linear interpolation of every field at time `t_s`, clamped to the ends. `None` when empty.
    pub fn sample_at(&self, t_s: f64) -> Option<TrajectorySample> {
        let first = self.samples.first()?;
        let last = self.samples.last()?;
        if t_s <= first.t_s {
            return Some(*first);
        }
        if t_s >= last.t_s {
            return Some(*last);
        }
        let k = self.samples.partition_point(|s| s.t_s <= t_s);
        let a = &self.samples[k - 1];
        let b = &self.samples[k];
        let w = (t_s - a.t_s) / (b.t_s - a.t_s);
        let lerp = |p: f64, q: f64| p + w * (q - p);
        let (a, b) = (&a.state, &b.state);
        Some(TrajectorySample {
            t_s,
            state: FullState {
                x_m: lerp(a.x_m, b.x_m),
                y_m: lerp(a.y_m, b.y_m),
                theta_rad: a.theta_rad + w * shared::angle::wrap_to_pi(b.theta_rad - a.theta_rad),
                v_mps: lerp(a.v_mps, b.v_mps),
                phi_rad: lerp(a.phi_rad, b.phi_rad),
                a_mps2: a.a_mps2,
                omega_radps: a.omega_radps,
            },
        })
    }

    /// Writes the trajectory as CSV with [`CSV_HEADER`].
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(w, "{CSV_HEADER}")?;
        for s in &self.samples {
            let t = s.t_s;
            let s = &s.state;
            writeln!(
                w,
                "{},{},{},{},{},{},{},{}",
                t, s.x_m, s.y_m, s.theta_rad, s.v_mps, s.phi_rad, s.a_mps2, s.omega_radps
            )?;
        }
        w.flush()
    }

    /// Reads a trajectory CSV written by [`Trajectory::write_csv`]; errors name the line.
    pub fn read_csv(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut lines = text.lines().enumerate();
        match lines.next() {
            Some((_, h)) if h.trim() == CSV_HEADER => {}
            _ => {
                return Err(format!(
                    "{}:1: expected header {CSV_HEADER}",
                    path.display()
                ))
            }
        }
        let mut samples = Vec::new();
        for (i, line) in lines {
            if line.trim().is_empty() {
                continue;
            }
            let vals: Result<Vec<f64>, _> =
                line.split(',').map(|f| f.trim().parse::<f64>()).collect();
            let vals = vals.map_err(|e| format!("{}:{}: {e}", path.display(), i + 1))?;
            if vals.len() != 8 || vals.iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "{}:{}: expected 8 finite numbers",
                    path.display(),
                    i + 1
                ));
            }
            samples.push(TrajectorySample {
                t_s: vals[0],
                state: FullState {
                    x_m: vals[1],
                    y_m: vals[2],
                    theta_rad: vals[3],
                    v_mps: vals[4],
                    phi_rad: vals[5],
                    a_mps2: vals[6],
                    omega_radps: vals[7],
                },
            });
        }
        Ok(Self { samples })
    }
}

impl Trajectory {
    /// A copy with every time shifted by `dt_s`.
    pub fn shifted(&self, dt_s: f64) -> Self {
        Self {
            samples: self
                .samples
                .iter()
                .map(|s| TrajectorySample {
                    t_s: s.t_s + dt_s,
                    ..*s
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_round_trips_csv() {
        let t = Trajectory {
            samples: vec![
                TrajectorySample {
                    t_s: 0.0,
                    state: FullState {
                        x_m: 0.0,
                        ..Default::default()
                    },
                },
                TrajectorySample {
                    t_s: 1.0,
                    state: FullState {
                        x_m: 2.0,
                        v_mps: 1.0,
                        ..Default::default()
                    },
                },
            ],
        };
        let m = t.sample_at(0.25).unwrap();
        assert!((m.state.x_m - 0.5).abs() < 1e-12 && (m.state.v_mps - 0.25).abs() < 1e-12);
        assert_eq!(t.sample_at(5.0).unwrap().state.x_m, 2.0);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        t.write_csv(&p).unwrap();
        assert_eq!(Trajectory::read_csv(&p).unwrap(), t);
        std::fs::write(&p, format!("{CSV_HEADER}\n1,2,x,4,5,6,7,8\n")).unwrap();
        assert!(Trajectory::read_csv(&p).unwrap_err().contains(":2:"));
    }
}
