//! The human-like hand force model shared by the scripted operator ([`crate::operator`]) and the
//! HMM training-data generator ([`crate::generator`]): what a hand does to a force joystick when
//! its owner wants to push with a given magnitude in a given direction, or lets go.
//!
//! [`Hand::step`] takes the wanted push (`Some(HandTarget)`, or `None` for a released stick) each
//! sample and returns the force `[f1, f2]` (N) on the joystick's force sensor:
//!
//! - **Smooth transitions**: a new direction, a press and a release follow a minimum-jerk profile
//!   over a rise time drawn per transition from [`HandParams::rise_time_s`] (100-300 ms: force
//!   rise and fall times of deliberate hand and wrist movements; minimum-jerk is the classic model
//!   of smooth voluntary movement, Flash and Hogan 1985).
//! - **Magnitude dip** while the direction turns (the hand relaxes its push as it rotates the
//!   force; fraction drawn from [`HandParams::dip_fraction`]) and **overshoot** of the new
//!   direction (fraction of the angle step drawn from [`HandParams::overshoot_fraction`],
//!   corrected within half a rise time).
//! - **Drift** of the push magnitude (first-order autoregressive, [`HandParams::drift_fraction`]
//!   over [`HandParams::drift_tau_s`]) and of the direction ([`HandParams::angle_noise_rad`]):
//!   a hand does not hold a constant force.
//! - **Coloured force noise** (first-order autoregressive per axis, standard deviation
//!   `noise_n + noise_fraction |F|`: motor noise grows with the force, Harris and Wolpert 1998)
//!   plus **physiological tremor** (8-12 Hz, [`HandParams::tremor_n`]).
//! - **Released stick** ([`ReleasedNoise`]): sensor noise, a resting hand's slow contact force and
//!   occasional brushes of the hand that can exceed the deadband for a few samples.
//! - A **direction bias** ([`HandParams::direction_bias_rad`]) that every push carries: an
//!   operator's "straight" is a few degrees off (the adaptation tests vary it).
//!
//! Deterministic for a seed; nothing allocates after construction.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The push the operator wants: magnitude and direction in the joystick plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandTarget {
    /// Wanted push magnitude, N.
    pub magnitude_n: f64,
    /// Wanted direction `atan2(f2, f1)`, rad (left positive).
    pub angle_rad: f64,
}

/// The released stick: what the force sensor reads without a deliberate push.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReleasedNoise {
    /// White sensor noise per axis, N (strain-gauge force sensors of this range: a few 10 mN).
    pub sensor_sigma_n: f64,
    /// Slow contact force of a hand resting on the stick, per axis, N (standard deviation).
    pub rest_sigma_n: f64,
    /// Correlation time of the resting contact force, s.
    pub rest_tau_s: f64,
    /// Brushes of the hand against the stick per minute (Poisson).
    pub brush_rate_per_min: f64,
    /// Peak force of a brush, N, drawn uniformly (its top end crosses the deadband, not the press
    /// threshold of `shared::force_scale`).
    pub brush_peak_n: (f64, f64),
    /// Duration of a brush (half-sine pulse), s, drawn uniformly.
    pub brush_duration_s: (f64, f64),
}

impl Default for ReleasedNoise {
    fn default() -> Self {
        Self {
            sensor_sigma_n: 0.05,
            rest_sigma_n: 0.25,
            rest_tau_s: 0.5,
            brush_rate_per_min: 6.0,
            brush_peak_n: (0.6, 2.5),
            brush_duration_s: (0.1, 0.4),
        }
    }
}

/// Parameters of the hand (see the module doc for the sources).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandParams {
    /// Rise (and fall) time of a transition, s, drawn uniformly per transition.
    pub rise_time_s: (f64, f64),
    /// Relative dip of the push magnitude while the direction turns, drawn uniformly.
    pub dip_fraction: (f64, f64),
    /// Overshoot of a direction change, fraction of the angle step, drawn uniformly.
    pub overshoot_fraction: (f64, f64),
    /// Relative drift of the push magnitude (standard deviation of the AR(1) factor).
    pub drift_fraction: f64,
    /// Correlation time of the magnitude drift, s.
    pub drift_tau_s: f64,
    /// Direction wobble of a held push (standard deviation), rad.
    pub angle_noise_rad: f64,
    /// Correlation time of the direction wobble, s.
    pub angle_noise_tau_s: f64,
    /// Force noise per axis independent of the push, N (standard deviation).
    pub noise_n: f64,
    /// Force noise per axis growing with the push, fraction of |F| (standard deviation).
    pub noise_fraction: f64,
    /// Correlation time of the force noise, s.
    pub noise_tau_s: f64,
    /// Tremor amplitude per axis, N.
    pub tremor_n: f64,
    /// Tremor frequency range, Hz (physiological tremor: 8-12 Hz).
    pub tremor_hz: (f64, f64),
    /// Constant bias of every push direction, rad.
    pub direction_bias_rad: f64,
    /// The released stick.
    pub released: ReleasedNoise,
}

impl Default for HandParams {
    fn default() -> Self {
        Self {
            rise_time_s: (0.1, 0.3),
            dip_fraction: (0.1, 0.4),
            overshoot_fraction: (0.0, 0.15),
            drift_fraction: 0.08,
            drift_tau_s: 2.0,
            angle_noise_rad: 1.5f64.to_radians(),
            angle_noise_tau_s: 0.4,
            noise_n: 0.15,
            noise_fraction: 0.03,
            noise_tau_s: 0.15,
            tremor_n: 0.1,
            tremor_hz: (8.0, 12.0),
            direction_bias_rad: 0.0,
            released: ReleasedNoise::default(),
        }
    }
}

/// Minimum-jerk step `10 s^3 - 15 s^4 + 6 s^5` on `[0, 1]` (0 before, 1 after).
pub fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
}

/// One smooth transition of a scalar from `from` to `to`, starting at `t0_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ramp {
    from: f64,
    to: f64,
    t0_s: f64,
    dur_s: f64,
    overshoot: f64,
    dip: f64,
}

impl Ramp {
    fn hold(v: f64) -> Self {
        Self {
            from: v,
            to: v,
            t0_s: 0.0,
            dur_s: 0.0,
            overshoot: 0.0,
            dip: 0.0,
        }
    }

    fn phase(&self, t_s: f64) -> f64 {
        if self.dur_s <= 0.0 {
            return 2.0;
        }
        (t_s - self.t0_s) / self.dur_s
    }

    /// Value at `t_s`: minimum-jerk, then an overshoot bump that peaks at the end of the rise and
    /// is corrected within half a rise time.
    fn value(&self, t_s: f64) -> f64 {
        let s = self.phase(t_s);
        let bump = if (0.5..1.5).contains(&s) {
            (std::f64::consts::PI * (s - 0.5)).sin()
        } else {
            0.0
        };
        self.from + (self.to - self.from) * (min_jerk(s) + self.overshoot * bump)
    }

    /// Magnitude factor of the dip while this (direction) ramp runs.
    fn dip_factor(&self, t_s: f64) -> f64 {
        let s = self.phase(t_s);
        if (0.0..1.0).contains(&s) {
            1.0 - self.dip * (std::f64::consts::PI * s).sin()
        } else {
            1.0
        }
    }
}

/// First-order autoregressive noise with a given standard deviation and correlation time (exact
/// discretisation of an Ornstein-Uhlenbeck process).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Ar1 {
    x: f64,
}

impl Ar1 {
    fn step(&mut self, rng: &mut ChaCha8Rng, dt_s: f64, sigma: f64, tau_s: f64) -> f64 {
        let a = (-dt_s / tau_s.max(1e-3)).exp();
        let z: f64 = StandardNormal.sample(rng);
        self.x = a * self.x + (1.0 - a * a).sqrt() * sigma * z;
        self.x
    }
}

/// A brush of the hand against the released stick.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Brush {
    t0_s: f64,
    dur_s: f64,
    peak_n: f64,
    angle_rad: f64,
}

/// The hand (see the module doc).
#[derive(Debug, Clone)]
pub struct Hand {
    params: HandParams,
    rng: ChaCha8Rng,
    t_s: f64,
    target: Option<HandTarget>,
    angle: Ramp,
    magnitude: Ramp,
    drift: Ar1,
    wobble: Ar1,
    noise: [Ar1; 2],
    rest: [Ar1; 2],
    tremor_hz: [f64; 2],
    tremor_phase: [f64; 2],
    brush: Option<Brush>,
}

impl Hand {
    /// A released hand; `seed` drives every random draw.
    pub fn new(params: HandParams, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let draw_hz = |rng: &mut ChaCha8Rng| uniform(rng, params.tremor_hz);
        let tremor_hz = [draw_hz(&mut rng), draw_hz(&mut rng)];
        let tremor_phase = [
            rng.random::<f64>() * std::f64::consts::TAU,
            rng.random::<f64>() * std::f64::consts::TAU,
        ];
        Self {
            params,
            rng,
            t_s: 0.0,
            target: None,
            angle: Ramp::hold(0.0),
            magnitude: Ramp::hold(0.0),
            drift: Ar1::default(),
            wobble: Ar1::default(),
            noise: [Ar1::default(); 2],
            rest: [Ar1::default(); 2],
            tremor_hz,
            tremor_phase,
            brush: None,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &HandParams {
        &self.params
    }

    /// The push currently wanted (`None`: released).
    pub fn target(&self) -> Option<HandTarget> {
        self.target
    }

    fn retarget(&mut self, target: Option<HandTarget>) {
        let t = self.t_s;
        let rise = uniform(&mut self.rng, self.params.rise_time_s);
        let m_now = self.magnitude.value(t).max(0.0) * self.angle.dip_factor(t);
        let a_now = self.angle.value(t);
        match (self.target, target) {
            (_, None) => {
                self.magnitude = Ramp {
                    from: m_now,
                    to: 0.0,
                    t0_s: t,
                    dur_s: rise,
                    ..Ramp::hold(0.0)
                };
                self.angle = Ramp::hold(a_now);
            }
            (None, Some(new)) => {
                self.magnitude = Ramp {
                    from: m_now,
                    to: new.magnitude_n.max(0.0),
                    t0_s: t,
                    dur_s: rise,
                    ..Ramp::hold(0.0)
                };
                self.angle = Ramp::hold(new.angle_rad);
            }
            (Some(old), Some(new)) => {
                if (new.angle_rad - old.angle_rad).abs() > 1e-12 {
                    let overshoot = uniform(&mut self.rng, self.params.overshoot_fraction);
                    let dip = uniform(&mut self.rng, self.params.dip_fraction);
                    self.angle = Ramp {
                        from: a_now,
                        to: new.angle_rad,
                        t0_s: t,
                        dur_s: rise,
                        overshoot,
                        dip,
                    };
                }
                if (new.magnitude_n - old.magnitude_n).abs() > 1e-12 {
                    self.magnitude = Ramp {
                        from: self.magnitude.value(t).max(0.0),
                        to: new.magnitude_n.max(0.0),
                        t0_s: t,
                        dur_s: rise,
                        ..Ramp::hold(0.0)
                    };
                }
            }
        }
        self.target = target;
    }

    /// Advances the hand by `dt_s` with the wanted push `target` and returns the sensor force
    /// `[f1, f2]`, N. A changed target starts a new transition from where the hand is.
    pub fn step(&mut self, dt_s: f64, target: Option<HandTarget>) -> [f64; 2] {
        let target = target.filter(|t| t.magnitude_n.is_finite() && t.angle_rad.is_finite());
        let dt = if dt_s.is_finite() {
            dt_s.clamp(0.0, 1.0)
        } else {
            0.0
        };
        self.t_s += dt;
        if target != self.target {
            self.retarget(target);
        }
        let p = self.params;
        let t = self.t_s;
        let dt_noise = dt.max(1e-6);
        let drift = self
            .drift
            .step(&mut self.rng, dt_noise, p.drift_fraction, p.drift_tau_s);
        let wobble = self.wobble.step(
            &mut self.rng,
            dt_noise,
            p.angle_noise_rad,
            p.angle_noise_tau_s,
        );
        let m_nom = self.magnitude.value(t).max(0.0) * self.angle.dip_factor(t);
        let m = m_nom * (1.0 + drift).max(0.0);
        let a = self.angle.value(t) + p.direction_bias_rad + wobble;
        let sigma = p.noise_n + p.noise_fraction * m;
        // The push's own noise fades with the push (a released hand does not shake the stick).
        let push_share = if self.magnitude.to > 0.0 || m_nom > 0.0 {
            (m_nom / self.magnitude.to.max(m_nom).max(1e-9)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let mut f = [m * a.cos(), m * a.sin()];
        #[allow(clippy::needless_range_loop)] // k indexes four per-axis arrays
        for k in 0..2 {
            let n = self.noise[k].step(&mut self.rng, dt_noise, sigma, p.noise_tau_s);
            let tremor = p.tremor_n
                * (std::f64::consts::TAU * self.tremor_hz[k] * t + self.tremor_phase[k]).sin();
            let rest = self.rest[k].step(
                &mut self.rng,
                dt_noise,
                p.released.rest_sigma_n,
                p.released.rest_tau_s,
            );
            let z: f64 = StandardNormal.sample(&mut self.rng);
            f[k] += push_share * (n + tremor) + rest + p.released.sensor_sigma_n * z;
        }
        // Brushes of the released hand.
        let released = self.target.is_none() && m_nom <= 1e-9;
        if let Some(b) = self.brush {
            if t >= b.t0_s + b.dur_s {
                self.brush = None;
            }
        }
        if released && self.brush.is_none() && p.released.brush_rate_per_min > 0.0 {
            let rate_per_s = p.released.brush_rate_per_min / 60.0;
            if self.rng.random::<f64>() < 1.0 - (-rate_per_s * dt).exp() {
                self.brush = Some(Brush {
                    t0_s: t,
                    dur_s: uniform(&mut self.rng, p.released.brush_duration_s),
                    peak_n: uniform(&mut self.rng, p.released.brush_peak_n),
                    angle_rad: self.rng.random::<f64>() * std::f64::consts::TAU,
                });
            }
        }
        if let Some(b) = self.brush {
            let s = ((t - b.t0_s) / b.dur_s.max(1e-6)).clamp(0.0, 1.0);
            let v = b.peak_n * (std::f64::consts::PI * s).sin();
            f[0] += v * b.angle_rad.cos();
            f[1] += v * b.angle_rad.sin();
        }
        f
    }
}

/// A uniform draw from `[lo, hi]` (`lo` when the range is empty or reversed).
fn uniform(rng: &mut ChaCha8Rng, range: (f64, f64)) -> f64 {
    let (lo, hi) = range;
    if hi > lo {
        lo + (hi - lo) * rng.random::<f64>()
    } else {
        lo
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(hand: &mut Hand, secs: f64, target: Option<HandTarget>) -> Vec<[f64; 2]> {
        (0..(secs * 50.0) as usize)
            .map(|_| hand.step(0.02, target))
            .collect()
    }

    #[test]
    fn a_press_rises_smoothly_to_the_wanted_push() {
        let mut hand = Hand::new(HandParams::default(), 1);
        let push = HandTarget {
            magnitude_n: 10.0,
            angle_rad: 0.0,
        };
        let f = run(&mut hand, 1.0, Some(push));
        let mag: Vec<f64> = f.iter().map(|x| x[0].hypot(x[1])).collect();
        assert!(mag[0] < 2.0, "first sample {}", mag[0]);
        let held = &mag[25..];
        let mean = held.iter().sum::<f64>() / held.len() as f64;
        assert!((mean - 10.0).abs() < 1.5, "{mean}");
    }

    #[test]
    fn a_direction_change_turns_smoothly_and_dips() {
        let mut hand = Hand::new(HandParams::default(), 2);
        let a = HandTarget {
            magnitude_n: 10.0,
            angle_rad: -0.3,
        };
        let b = HandTarget {
            angle_rad: 0.3,
            ..a
        };
        run(&mut hand, 1.0, Some(a));
        let f = run(&mut hand, 1.0, Some(b));
        let ang: Vec<f64> = f.iter().map(|x| x[1].atan2(x[0])).collect();
        assert!(ang[0] < 0.0, "starts where it was: {}", ang[0]);
        assert!(ang[30] > 0.2, "arrives: {}", ang[30]);
        for w in ang.windows(2).take(15) {
            assert!((w[1] - w[0]).abs() < 0.35, "no jump: {w:?}");
        }
    }

    #[test]
    fn a_released_stick_stays_mostly_inside_the_deadband_and_is_deterministic() {
        let mut hand = Hand::new(HandParams::default(), 3);
        let f = run(&mut hand, 60.0, None);
        let above = f
            .iter()
            .filter(|x| x[0].hypot(x[1]) >= shared::force_scale::DEADBAND_N)
            .count();
        assert!(above > 0 && above < f.len() / 20, "{above} samples above");
        let mut again = Hand::new(HandParams::default(), 3);
        assert_eq!(f, run(&mut again, 60.0, None));
    }

    #[test]
    fn non_finite_inputs_give_finite_forces() {
        let mut hand = Hand::new(HandParams::default(), 4);
        let bad = HandTarget {
            magnitude_n: f64::NAN,
            angle_rad: 0.0,
        };
        for dt in [f64::NAN, -1.0, 0.02, 1e9] {
            let f = hand.step(dt, Some(bad));
            assert!(f[0].is_finite() && f[1].is_finite());
        }
    }
}
