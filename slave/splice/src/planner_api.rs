//! The seam between the splicer and the planner: the [`SplicePlanner`] trait (intended plan,
//! obstacle-free connector of eq. 20, collision check), so selection and the think worker can be
//! tested with a simple stand-in and run with the real planner in the product.

use std::time::Instant;

use shared::scenario::{Bounds, Obstacle, Pose};
use shared::state::FullState;
use shared::vehicle::VehicleParams;
use vehicle_model::trajectory::Trajectory;

use super::error::BoxError;

/// What the intended trajectory must do.
#[derive(Debug, Clone, Copy)]
pub struct IntendedRequest<'a> {
    /// Full state at the start (the original trajectory's node at t0).
    pub start: FullState,
    /// Poses to pass through in order (the temporary goal, or case 3's middle goals).
    pub via: &'a [Pose],
    /// Final goal (full state, normally at rest).
    pub goal: FullState,
    /// All obstacles known now (including a newly revealed one).
    pub obstacles: &'a [Obstacle],
    /// Map bounds.
    pub bounds: &'a Bounds,
    /// Give up after this instant.
    pub deadline: Option<Instant>,
}

/// The planner operations a splice needs. Implementations must be pure (same inputs, same
/// output) and shareable between the worker's threads.
pub trait SplicePlanner: Sync {
    /// The vehicle planned for.
    fn vehicle(&self) -> &VehicleParams;

    /// A min-time, collision-free trajectory for `req`, times from 0.
    fn intended(&self, req: &IntendedRequest<'_>) -> Result<Trajectory, BoxError>;

    /// The intended trajectory of a think (what [`super::intended::plan_intended`] calls): by
    /// default [`Self::intended`]; an implementation may plan it with a cheaper node policy than
    /// its initial plans, since the think's time budget is tight and the planner verifies every
    /// result at fine resolution anyway.
    fn splice_intended(&self, req: &IntendedRequest<'_>) -> Result<Trajectory, BoxError> {
        self.intended(req)
    }

    /// The connector of eq. 20: full state fixed at both ends, no obstacle constraints, min time;
    /// times from 0; first and last samples equal `start` and `goal`.
    fn connector(
        &self,
        start: FullState,
        goal: FullState,
        deadline: Option<Instant>,
    ) -> Result<Trajectory, BoxError>;

    /// The connector of a candidate (what selection calls): by default [`Self::connector`],
    /// ignoring the request's guess and duration cap. An implementation may start from
    /// `req.guess` and give up on a connector that cannot be shorter than
    /// `req.max_duration_s` (such a connector cannot beat the best candidate, so selection
    /// would discard it anyway).
    fn candidate_connector(&self, req: &ConnectorRequest<'_>) -> Result<Trajectory, BoxError> {
        self.connector(req.start, req.goal, req.deadline)
    }

    /// True when the vehicle footprint along `traj` touches no obstacle and stays in `bounds`.
    fn collision_free(&self, traj: &Trajectory, obstacles: &[Obstacle], bounds: &Bounds) -> bool;
}

/// One candidate's connector (eq. 20) as selection asks for it.
#[derive(Debug, Clone, Copy)]
pub struct ConnectorRequest<'a> {
    /// Full state at the first junction (on the original trajectory).
    pub start: FullState,
    /// Full state at the second junction (on the intended trajectory).
    pub goal: FullState,
    /// A guess between the two junctions, times from 0 ([`junction_guess`]); `None`: the
    /// planner's own.
    pub guess: Option<&'a Trajectory>,
    /// A connector longer than this cannot beat the best candidate found so far, s (`None`:
    /// no candidate yet).
    pub max_duration_s: Option<f64>,
    /// Give up after this instant.
    pub deadline: Option<Instant>,
}

/// A guess for the connector from `original`'s node `on` to `intended`'s node `jn` (both in the
/// current trajectory's time base): the intended trajectory between the two junction times, with
/// the difference between the original's and the intended's state at the first junction blended
/// out linearly in time, so that it starts at the first junction's state and ends at the
/// second's. The intended trajectory is planned around the known obstacles from the same start
/// node, so a connector near it is a short, nearly feasible piece (the planner's own guess is a
/// Hermite curve between the two poses). `None` when the intended junction is not at least
/// [`MIN_GUESS_DURATION_S`] after the original one.
pub fn junction_guess(
    original: &Trajectory,
    on: usize,
    intended: &Trajectory,
    jn: usize,
) -> Option<Trajectory> {
    junction_guess_between(
        original.samples.get(on)?,
        intended,
        intended.samples.get(jn)?,
    )
}

/// [`junction_guess`] between two junction samples `o` (on the original) and `q` (on
/// `intended`), which may lie between nodes.
pub fn junction_guess_between(
    o: &shared::state::TrajectorySample,
    intended: &Trajectory,
    q: &shared::state::TrajectorySample,
) -> Option<Trajectory> {
    let (t_a, t_b) = (o.t_s, q.t_s);
    if (t_b - t_a).is_nan() || t_b - t_a < MIN_GUESS_DURATION_S {
        return None;
    }
    let at_a = intended.sample_at(t_a)?;
    let d = [
        o.state.x_m - at_a.state.x_m,
        o.state.y_m - at_a.state.y_m,
        shared::angle::wrap_to_pi(o.state.theta_rad - at_a.state.theta_rad),
        o.state.v_mps - at_a.state.v_mps,
        o.state.phi_rad - at_a.state.phi_rad,
    ];
    let span = t_b - t_a;
    let mut times: Vec<f64> = vec![t_a];
    times.extend(
        intended
            .samples
            .iter()
            .map(|s| s.t_s)
            .filter(|&t| t > t_a + 1e-9 && t < t_b - 1e-9),
    );
    times.push(t_b);
    let samples = times
        .iter()
        .map(|&t| {
            let mut s = intended.sample_at(t).unwrap_or(*q);
            let w = 1.0 - (t - t_a) / span;
            s.state.x_m += w * d[0];
            s.state.y_m += w * d[1];
            s.state.theta_rad += w * d[2];
            s.state.v_mps += w * d[3];
            s.state.phi_rad += w * d[4];
            s.t_s = t - t_a;
            s
        })
        .collect::<Vec<_>>();
    let mut guess = Trajectory { samples };
    if let Some(first) = guess.samples.first_mut() {
        first.state = o.state;
    }
    if let Some(last) = guess.samples.last_mut() {
        let theta = last.state.theta_rad;
        last.state = q.state;
        last.state.theta_rad = theta + shared::angle::wrap_to_pi(q.state.theta_rad - theta);
    }
    Some(guess)
}

/// Shortest span between the junctions for which [`junction_guess`] gives a guess, s.
pub const MIN_GUESS_DURATION_S: f64 = 0.2;

/// Intervals of a connector OCP under [`ConnectorNodes::Fixed`], and the most under
/// [`ConnectorNodes::DEFAULT`]: the connectors of case 2 last 2-5 s, so 25 intervals give
/// 0.1-0.2 s nodes.
pub const DEFAULT_CONNECTOR_INTERVALS: usize = 25;

/// SQP iteration cap of a connector OCP, all of `solve_connector`'s paced attempts together.
/// 30 leaves the candidates of a real-process case-3 splice unsolved (they need a manoeuvre
/// towards the first middle goal); 60 solves them, and the cheapest-bound-first pruning keeps
/// most candidates from being solved at all (`docs/splice/README.md`).
pub const CONNECTOR_MAX_SQP_ITERATIONS: usize = 60;

/// How many intervals a connector OCP gets.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum ConnectorNodes {
    /// Always this many.
    Fixed(usize),
    /// `ceil(expected_s * intervals_per_s)` clamped to `[min, max]`, with the expected duration
    /// the connector guess's (chord and speeds, see [`planner::ocp::connector_guess`]),
    /// like the planner's nodes per second of warm-start duration.
    PerSecond {
        /// Intervals per second of expected duration.
        intervals_per_s: f64,
        /// At least this many.
        min: usize,
        /// At most this many.
        max: usize,
    },
}

impl ConnectorNodes {
    /// The default policy: 6 intervals per second, 10 to 25 intervals (case 2's connectors of
    /// 2-4 s get 13-25 nodes; the verifier checks the footprint every 5 cm in between).
    pub const DEFAULT: ConnectorNodes = ConnectorNodes::PerSecond {
        intervals_per_s: 6.0,
        min: 10,
        max: DEFAULT_CONNECTOR_INTERVALS,
    };

    /// Intervals for a connector expected to last `expected_s`.
    pub fn intervals(&self, expected_s: f64) -> usize {
        match *self {
            ConnectorNodes::Fixed(n) => n.max(1),
            ConnectorNodes::PerSecond {
                intervals_per_s,
                min,
                max,
            } => {
                let n = (expected_s * intervals_per_s).ceil();
                let n = if n.is_finite() && n > 0.0 {
                    n as usize
                } else {
                    min
                };
                n.clamp(min.max(1), max.max(min.max(1)))
            }
        }
    }
}

/// The product's [`SplicePlanner`]: [`planner::plan::plan`] for the intended trajectory,
/// one [`planner::ocp::solve_ocp`] from the connector guess for each connector, and
/// [`planner::verify::collision_free`] (true rectangular footprint, parry2d) for the
/// collision filter.
///
/// Connectors fail fast: one SQP run of at most [`CONNECTOR_MAX_SQP_ITERATIONS`] from the
/// full-pace guess (`solve_connector` retries twice more from slower guesses, which tripled the
/// cost of exactly the candidates that are not worth it: case 2's (1, 0) failed after 90
/// iterations and 500-1000 ms). A failed connector is a rejected candidate; the next think can
/// try again.
#[derive(Debug, Clone)]
pub struct OcpSplicePlanner {
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// Options of [`SplicePlanner::intended`] (initial plans; deadline replaced by the request's).
    pub plan_options: planner::plan::PlanOptions,
    /// Intervals per second of [`SplicePlanner::splice_intended`] (the think's intended plan;
    /// otherwise `plan_options`). Default [`SPLICE_INTENDED_INTERVALS_PER_S`].
    pub splice_intervals_per_s: f64,
    /// Smallest intervals per leg of the think's intended plan (`plan_options.min_intervals`
    /// otherwise).
    pub splice_min_intervals: usize,
    /// RK4 sub-steps per interval of the think's intended plan (`plan_options.ocp` otherwise).
    /// Default [`SPLICE_INTENDED_RK4_SUBSTEPS`].
    pub splice_rk4_substeps: usize,
    /// Corridor rebuilds of the think's intended plan (`plan_options.corridor_rebuilds`
    /// otherwise).
    pub splice_corridor_rebuilds: usize,
    /// Extra corridor box margin of the think's intended plan's first attempt, m
    /// (`plan_options.corridor.margin_m` otherwise; retries add `margin_step_m` to it). Default
    /// [`SPLICE_INTENDED_BOX_MARGIN_M`].
    pub splice_box_margin_m: f64,
    /// SQP iteration cap of each OCP of the think's intended plan (`plan_options.ocp`
    /// otherwise). Default [`SPLICE_INTENDED_MAX_SQP_ITERATIONS`].
    pub splice_max_sqp_iterations: usize,
    /// Margin repairs per attempt of the think's intended plan (`plan_options.margin_repairs`
    /// otherwise). Default [`SPLICE_INTENDED_MARGIN_REPAIRS`].
    pub splice_margin_repairs: usize,
    /// Options of the connector OCPs (deadline replaced by the job's).
    pub connector_options: planner::ocp::OcpOptions,
    /// Intervals of each connector OCP.
    pub connector_nodes: ConnectorNodes,
    /// Clearance a connector must keep from every obstacle to pass the collision filter, m
    /// (0: any clearance above contact). Connectors carry no obstacle constraints of their own,
    /// so this is the only room they leave for tracking error.
    pub connector_clearance_margin_m: f64,
    /// Start each candidate's connector OCP from the junctions' guess ([`junction_guess`]),
    /// falling back to the planner's own guesses within the same iteration cap. Off by
    /// default: it makes the case-3 splices cheaper (corpus CPU p50 745 -> 614 ms) and shorter,
    /// but in the lockstep wall scene its connector drives the footprint within 0.05 m of the
    /// wall (`lockstep::blocked` test), which the planner's own guesses do not.
    pub connector_guess_from_junctions: bool,
    /// Bound each candidate's connector duration by what could still beat the best candidate
    /// ([`ConnectorRequest::max_duration_s`]).
    pub cap_connectors: bool,
}

impl OcpSplicePlanner {
    /// Default options for `vehicle`.
    pub fn new(vehicle: VehicleParams) -> Self {
        Self {
            vehicle,
            plan_options: Default::default(),
            // Eq. 20's two-point constraint is on the state; the first interval holds the
            // original's control at the first junction (the vehicle's command there), with its
            // own step length. The last interval's control is free: holding the intended
            // trajectory's control there makes every junction where the intended trajectory
            // brakes at full speed infeasible (v_max + |a| h one node earlier), and those failing
            // candidates dominate case 3's think (`docs/splice/README.md`).
            // Both junction samples still equal the full states they join (a, omega included);
            // the control switches at the second junction as it does at every node.
            // A deterministic iteration cap instead of a wall-clock budget: connectors that need
            // more SQP iterations are the long detours no selection would keep, and they
            // dominate the think time.
            connector_options: planner::ocp::OcpOptions {
                fix_last_interval_control: false,
                free_boundary_steps: true,
                max_sqp_iterations: CONNECTOR_MAX_SQP_ITERATIONS,
                ..Default::default()
            },
            connector_nodes: ConnectorNodes::DEFAULT,
            connector_clearance_margin_m: 0.0,
            connector_guess_from_junctions: false,
            cap_connectors: false,
            splice_intervals_per_s: SPLICE_INTENDED_INTERVALS_PER_S,
            splice_min_intervals: SPLICE_INTENDED_MIN_INTERVALS,
            splice_rk4_substeps: SPLICE_INTENDED_RK4_SUBSTEPS,
            splice_corridor_rebuilds: planner::plan::PlanOptions::default().corridor_rebuilds,
            splice_box_margin_m: SPLICE_INTENDED_BOX_MARGIN_M,
            splice_max_sqp_iterations: SPLICE_INTENDED_MAX_SQP_ITERATIONS,
            splice_margin_repairs: SPLICE_INTENDED_MARGIN_REPAIRS,
        }
    }

    fn plan_with(
        &self,
        req: &IntendedRequest<'_>,
        mut options: planner::plan::PlanOptions,
    ) -> Result<Trajectory, BoxError> {
        options.deadline = req.deadline;
        let out = planner::plan::plan(&planner::plan::PlanRequest {
            vehicle: &self.vehicle,
            bounds: *req.bounds,
            obstacles: req.obstacles,
            start: req.start,
            goal: req.goal,
            via: req.via,
            options,
        })?;
        tracing::debug!(report = ?out.report, "splice planner: plan");
        Ok(out.trajectory)
    }
}

/// Intervals per second (of warm-start duration) of the think's intended plan; the planner's
/// default for initial plans is 3. With [`SPLICE_INTENDED_RK4_SUBSTEPS`] RK4 sub-steps per
/// interval the coarse grid still meets the verifier's defect tolerance (1e-3 against a fine
/// re-integration): with one sub-step, legs at about 1.4 per s fail it and are re-planned with
/// 50 % more intervals. Of the settings measured (`slave splice --intended-intervals-per-s X
/// --intended-min-intervals M --intended-rk4-substeps R`, table in `docs/splice/README.md`),
/// this one gives the fastest intended plan on cases 2 and 3 with integrated totals within a
/// few percent of the others (different local optima, not systematically better or worse).
/// Every intended plan is verified by the planner (fine RK4 re-integration, footprint against
/// every obstacle every 5 cm) before it is returned, so fewer nodes cost no safety; a leg that
/// fails is retried with 50 % more nodes. The corridor rebuild is kept: without it the total is
/// 1.4 s worse on case 2.
pub const SPLICE_INTENDED_INTERVALS_PER_S: f64 = 1.0;

/// Extra corridor box margin of the think's intended plan, m. The corridor keeps the disk
/// centres at the nodes, 0.5-0.7 s apart at [`SPLICE_INTENDED_INTERVALS_PER_S`]; between them
/// the footprint can cut under the planning clearance margin, which makes the verifier refuse
/// first attempts. 0.05 and 0.1 m were measured on the think corpus and neither made the plan
/// cheaper (longer t_f instead; `docs/splice/README.md`), so none is added.
pub const SPLICE_INTENDED_BOX_MARGIN_M: f64 = 0.0;

/// SQP iteration cap of each OCP of the think's intended plan: the planner's 100. 40 was
/// measured on the think corpus (a little cheaper, longer t_f in two splices;
/// `docs/splice/README.md`).
pub const SPLICE_INTENDED_MAX_SQP_ITERATIONS: usize = 100;

/// Margin repairs per attempt of the think's intended plan
/// ([`planner::plan::PlanOptions::margin_repairs`]): none. The stitched case-2 intended plans
/// mostly fail their first verification by a dip below the margin beside obstacle 3, between
/// nodes 0.7 s apart, and 2 repairs make those splices faster (52 recorded splice jobs: case-2
/// p50 213 -> 138 ms; t_f shorter in 7, longer in 1). But the repaired plan keeps only the
/// verifier's margin where the retry's finer grid kept 0.05 m more box margin, and in the live
/// demo (case 2, 100 ms, seeds 1-10, twice) 2 of 20 runs with the repair touched obstacle 3 on
/// the southern route, against 0 of 10 without it in the same hour (`docs/planner/README.md`,
/// "Margin repair").
pub const SPLICE_INTENDED_MARGIN_REPAIRS: usize = 0;

/// Smallest intervals per leg of the think's intended plan (the planner's default is 20, which
/// over-resolves the short leg to a temporary goal); see [`SPLICE_INTENDED_INTERVALS_PER_S`].
pub const SPLICE_INTENDED_MIN_INTERVALS: usize = 8;

/// RK4 sub-steps per interval of the think's intended plan (the planner's default is 1); see
/// [`SPLICE_INTENDED_INTERVALS_PER_S`].
pub const SPLICE_INTENDED_RK4_SUBSTEPS: usize = 2;

impl SplicePlanner for OcpSplicePlanner {
    fn vehicle(&self) -> &VehicleParams {
        &self.vehicle
    }

    fn intended(&self, req: &IntendedRequest<'_>) -> Result<Trajectory, BoxError> {
        self.plan_with(req, self.plan_options.clone())
    }

    fn splice_intended(&self, req: &IntendedRequest<'_>) -> Result<Trajectory, BoxError> {
        let mut options = self.plan_options.clone();
        options.intervals_per_s = self.splice_intervals_per_s;
        options.min_intervals = self.splice_min_intervals.clamp(1, options.max_intervals);
        options.corridor_rebuilds = self.splice_corridor_rebuilds;
        options.ocp.rk4_substeps = self.splice_rk4_substeps.max(1);
        options.corridor.margin_m += self.splice_box_margin_m.max(0.0);
        options.ocp.max_sqp_iterations = self.splice_max_sqp_iterations.max(1);
        options.margin_repairs = self.splice_margin_repairs;
        // From the moving vehicle the first leg's first interval holds the original's control:
        // its own step length keeps it feasible (see `OcpOptions::free_boundary_steps`).
        options.ocp.free_boundary_steps = true;
        self.plan_with(req, options)
    }

    fn connector(
        &self,
        start: FullState,
        goal: FullState,
        deadline: Option<Instant>,
    ) -> Result<Trajectory, BoxError> {
        use planner::ocp::connector_guess;
        let mut opts = self.connector_options.clone();
        opts.deadline = deadline;
        // The expected duration is the guess's own (trapezoidal profile along a Hermite curve);
        // the OCP resamples the guess to its n + 1 nodes.
        let guess = connector_guess(&self.vehicle, &start, &goal, DEFAULT_CONNECTOR_INTERVALS);
        let n = self.connector_nodes.intervals(guess.duration_s());
        // `solve_connector` tries slower-paced guesses when the full-pace one does not converge,
        // all attempts together within the one iteration cap.
        Ok(planner::ocp::solve_connector(&self.vehicle, start, goal, n, &opts)?.trajectory)
    }

    fn candidate_connector(&self, req: &ConnectorRequest<'_>) -> Result<Trajectory, BoxError> {
        let mut opts = self.connector_options.clone();
        opts.deadline = req.deadline;
        if let Some(cap_s) = req.max_duration_s {
            if self.cap_connectors {
                if cap_s.is_nan() || cap_s <= 2.0 * opts.t_f_min_s {
                    return Err(Box::new(ConnectorCannotBeat {
                        max_duration_s: cap_s,
                    }));
                }
                opts.t_f_max_s = opts.t_f_max_s.min(cap_s);
            }
        }
        let guess = req.guess.filter(|_| self.connector_guess_from_junctions);
        let Some(guess) = guess else {
            let guess = planner::ocp::connector_guess(
                &self.vehicle,
                &req.start,
                &req.goal,
                DEFAULT_CONNECTOR_INTERVALS,
            );
            let n = self.connector_nodes.intervals(guess.duration_s());
            return Ok(planner::ocp::solve_connector(
                &self.vehicle,
                req.start,
                req.goal,
                n,
                &opts,
            )?
            .trajectory);
        };
        // From the junctions' guess first; when it does not converge, the iterations left go to
        // the planner's own paced guesses.
        let n = self.connector_nodes.intervals(guess.duration_s());
        let spec = planner::ocp::OcpSpec {
            vehicle: &self.vehicle,
            start: req.start,
            goal: req.goal,
            boxes: None,
            guess,
            n_intervals: n,
        };
        match planner::ocp::sqp::solve_counted(&spec, &opts) {
            Ok(sol) => Ok(sol.trajectory),
            Err((planner::ocp::OcpError::NotConverged { .. }, its, _))
                if its + 5 <= opts.max_sqp_iterations =>
            {
                opts.max_sqp_iterations -= its;
                Ok(
                    planner::ocp::solve_connector(&self.vehicle, req.start, req.goal, n, &opts)?
                        .trajectory,
                )
            }
            Err((e, _, _)) => Err(Box::new(e)),
        }
    }

    fn collision_free(&self, traj: &Trajectory, obstacles: &[Obstacle], bounds: &Bounds) -> bool {
        planner::verify::clear_by(
            traj,
            &self.vehicle,
            obstacles,
            bounds,
            self.connector_clearance_margin_m,
        )
    }
}

/// A connector refused before solving: the most it may last to beat the best candidate is too
/// short for any OCP.
#[derive(Debug, thiserror::Error)]
#[error("connector cannot beat the best candidate (it would have to last at most {max_duration_s:.3} s)")]
pub struct ConnectorCannotBeat {
    /// The duration cap, s.
    pub max_duration_s: f64,
}

/// A stand-in planner for unit tests: straight-line interpolation of the full state, double
/// circle collision check at every sample.
#[cfg(test)]
pub(crate) mod test_support {
    use super::*;
    use crate::geometry::pose_is_clear;
    use shared::state::TrajectorySample;

    /// Interpolates the full state linearly over `2 + distance / 2` seconds in `n` intervals.
    pub fn lerp_trajectory(start: FullState, goal: FullState, n: usize) -> Trajectory {
        let d = ((goal.x_m - start.x_m).powi(2) + (goal.y_m - start.y_m).powi(2)).sqrt();
        lerp_trajectory_over(start, goal, n, 2.0 + d / 2.0)
    }

    /// Interpolates the full state linearly over `t_f` seconds in `n` intervals.
    pub fn lerp_trajectory_over(
        start: FullState,
        goal: FullState,
        n: usize,
        t_f: f64,
    ) -> Trajectory {
        let a = start.to_array();
        let b = goal.to_array();
        let samples = (0..=n)
            .map(|k| {
                let w = k as f64 / n as f64;
                let l = |i: usize| a[i] + w * (b[i] - a[i]);
                TrajectorySample {
                    t_s: w * t_f,
                    state: FullState {
                        x_m: l(0),
                        y_m: l(1),
                        theta_rad: l(2),
                        v_mps: l(3),
                        phi_rad: l(4),
                        a_mps2: l(5),
                        omega_radps: l(6),
                    },
                }
            })
            .collect();
        Trajectory { samples }
    }

    /// The stand-in planner. `intended` goes straight through the via points.
    pub struct LerpPlanner {
        pub vehicle: VehicleParams,
        /// Connector calls fail when the goal x exceeds this (to exercise solver failures).
        pub fail_connector_beyond_x_m: f64,
        /// Connectors take `chord / this` seconds instead of `2 + chord / 2` (for the pruning
        /// tests: with junction speeds and this speed at `v_max` the lower bound is tight).
        pub connector_speed_mps: Option<f64>,
    }

    impl Default for LerpPlanner {
        fn default() -> Self {
            Self {
                vehicle: VehicleParams::default(),
                fail_connector_beyond_x_m: f64::INFINITY,
                connector_speed_mps: None,
            }
        }
    }

    #[derive(Debug, thiserror::Error)]
    #[error("stand-in connector refuses goal x = {0}")]
    pub struct Refused(pub f64);

    impl SplicePlanner for LerpPlanner {
        fn vehicle(&self) -> &VehicleParams {
            &self.vehicle
        }

        fn intended(&self, req: &IntendedRequest<'_>) -> Result<Trajectory, BoxError> {
            let mut points = vec![req.start];
            points.extend(req.via.iter().map(|p| FullState {
                v_mps: 1.0,
                ..FullState::at_rest(p.x, p.y, p.theta)
            }));
            points.push(req.goal);
            let mut out = Trajectory::default();
            for w in points.windows(2) {
                let leg = lerp_trajectory(w[0], w[1], 20);
                let t_off = out.end_time_s();
                let skip = usize::from(!out.samples.is_empty());
                out.samples
                    .extend(leg.shifted(t_off).samples.into_iter().skip(skip));
            }
            Ok(out)
        }

        fn connector(
            &self,
            start: FullState,
            goal: FullState,
            _deadline: Option<Instant>,
        ) -> Result<Trajectory, BoxError> {
            if goal.x_m > self.fail_connector_beyond_x_m {
                return Err(Box::new(Refused(goal.x_m)));
            }
            match self.connector_speed_mps {
                Some(v) => {
                    let d = (goal.x_m - start.x_m).hypot(goal.y_m - start.y_m);
                    Ok(lerp_trajectory_over(start, goal, 10, (d / v).max(0.1)))
                }
                None => Ok(lerp_trajectory(start, goal, 10)),
            }
        }

        fn collision_free(
            &self,
            traj: &Trajectory,
            obstacles: &[Obstacle],
            bounds: &Bounds,
        ) -> bool {
            traj.samples.iter().all(|s| {
                pose_is_clear(
                    &self.vehicle,
                    obstacles,
                    bounds,
                    [s.state.x_m, s.state.y_m, s.state.theta_rad],
                    0.0,
                )
            })
        }
    }
}

#[cfg(test)]
mod real_tests {
    use super::*;

    fn moving(x: f64, y: f64, theta: f64) -> FullState {
        FullState {
            v_mps: 2.0,
            ..FullState::at_rest(x, y, theta)
        }
    }

    /// An original along y = 0 and an intended that veers left, both at 2 m/s, from x = 0 at
    /// t = 0 (samples every 0.5 s).
    fn original_and_intended() -> (Trajectory, Trajectory) {
        let sample = |t: f64, s: FullState| shared::state::TrajectorySample { t_s: t, state: s };
        let original = Trajectory {
            samples: (0..=20)
                .map(|k| {
                    let t = 0.5 * k as f64;
                    sample(t, moving(2.0 * t, 0.0, 0.0))
                })
                .collect(),
        };
        let intended = Trajectory {
            samples: (0..=20)
                .map(|k| {
                    let t = 0.5 * k as f64;
                    let th = (0.05 * t).min(0.4);
                    sample(t, moving(2.0 * t, 0.1 * t * t, th))
                })
                .collect(),
        };
        (original, intended)
    }

    #[test]
    fn the_junction_guess_runs_between_both_junction_states() {
        let (o, q) = original_and_intended();
        let g = junction_guess(&o, 2, &q, 10).unwrap();
        assert_eq!(g.samples[0].state, o.samples[2].state);
        assert_eq!(g.samples[0].t_s, 0.0);
        let last = g.samples.last().unwrap();
        assert_eq!(last.state, q.samples[10].state);
        assert!((last.t_s - (q.samples[10].t_s - o.samples[2].t_s)).abs() < 1e-12);
        assert!(g.samples.windows(2).all(|w| w[1].t_s > w[0].t_s));
        // An intended junction before the original one gives no guess.
        assert!(junction_guess(&o, 10, &q, 2).is_none());
        assert!(junction_guess(&o, 99, &q, 2).is_none());
    }

    #[test]
    fn a_candidate_connector_from_the_junction_guess_meets_both_states_and_its_cap() {
        let (o, q) = original_and_intended();
        let mut p = OcpSplicePlanner::new(VehicleParams::default());
        p.cap_connectors = true;
        let (start, goal) = (o.samples[2].state, q.samples[10].state);
        let g = junction_guess(&o, 2, &q, 10).unwrap();
        let req = ConnectorRequest {
            start,
            goal,
            guess: Some(&g),
            max_duration_s: None,
            deadline: None,
        };
        let c = p.candidate_connector(&req).unwrap();
        for (a, b) in [
            (c.samples[0].state, start),
            (c.samples.last().unwrap().state, goal),
        ] {
            for (x, y) in a.to_array().iter().zip(b.to_array()) {
                assert!((x - y).abs() < 1e-6, "{a:?} vs {b:?}");
            }
        }
        // A cap above the connector's duration keeps it; one below gives no longer connector.
        let t = c.duration_s();
        let capped = p
            .candidate_connector(&ConnectorRequest {
                max_duration_s: Some(t + 0.5),
                ..req
            })
            .unwrap();
        assert!(capped.duration_s() <= t + 0.5 + 1e-9);
        match p.candidate_connector(&ConnectorRequest {
            max_duration_s: Some(0.5 * t),
            ..req
        }) {
            Ok(x) => panic!(
                "a connector of {} s beat its {} s cap",
                x.duration_s(),
                0.5 * t
            ),
            Err(e) => eprintln!("capped: {e}"),
        }
        let e = p
            .candidate_connector(&ConnectorRequest {
                max_duration_s: Some(0.01),
                ..req
            })
            .unwrap_err();
        assert!(e.downcast_ref::<ConnectorCannotBeat>().is_some(), "{e}");
    }

    #[test]
    fn real_connector_meets_both_full_states() {
        let p = OcpSplicePlanner::new(VehicleParams::default());
        let start = FullState {
            v_mps: 2.0,
            a_mps2: 0.5,
            phi_rad: 0.1,
            omega_radps: -0.2,
            ..FullState::at_rest(0.0, 0.0, 0.0)
        };
        let goal = FullState {
            v_mps: 2.5,
            a_mps2: -0.3,
            phi_rad: -0.05,
            omega_radps: 0.1,
            ..FullState::at_rest(6.0, 2.0, 0.4)
        };
        let t = std::time::Instant::now();
        let c = p.connector(start, goal, None).unwrap();
        eprintln!(
            "connector {:.3} s in {:.1} ms",
            c.duration_s(),
            t.elapsed().as_secs_f64() * 1e3
        );
        let first = c.samples[0].state.to_array();
        let last = c.samples.last().unwrap().state.to_array();
        for k in 0..7 {
            assert!(
                (first[k] - start.to_array()[k]).abs() < 1e-6,
                "first {k}: {first:?}"
            );
            assert!(
                (last[k] - goal.to_array()[k]).abs() < 1e-6,
                "last {k}: {last:?}"
            );
        }
    }
}
