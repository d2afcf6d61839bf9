//! Tracking metrics of a trace: the paper's cost (45), IAE and ISE per axis, maximum error,
//! control effort, saturated fractions, the chatter index and compute time.
//!
//! **Chatter index.** For each command `j` with limit `L_j` (an unlimited one is scaled by its
//! largest magnitude over the run instead), the mean over the samples after the settling time of
//! `|ū_j,n − ū_j,n−1| / L_j`, where `ū` is the command clipped to the limits (what the actuator
//! is asked for; the plant's own disturbances are not counted); the index is the largest over
//! the commands. It is the average fraction of the actuator's range the command jumps by per
//! sample: a command that tracks a smooth reference moves by well under 1 % of its range a
//! sample (the paper's robot on the eight: about 0.002), one that switches between its limits
//! every sample scores 2. [`CHATTER_BOUND`] is the bound the tuner holds designs to.

use crate::harness::{Sample, Trace};

/// Metrics of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct Metrics {
    /// Paper eq. (45): `Σ_n ½ Σ_i e_i,n²` over all samples.
    pub cost: f64,
    /// The same sum over samples with `t ≥ settle_time`.
    pub cost_after_settle: f64,
    /// Integral of absolute error per tracked state, `Σ |e| T`.
    pub iae: Vec<f64>,
    /// Integral of squared error per tracked state, `Σ e² T`.
    pub ise: Vec<f64>,
    /// `max_n ‖e_n‖`.
    pub max_error: f64,
    /// Control effort `Σ_n ‖u_n − u_{n−1}‖²` of the controller's commands.
    pub effort: f64,
    /// Fraction of samples where an applied input was clipped.
    pub saturated_fraction: f64,
    /// The same fraction over the samples with `t ≥ settle_time` (0 when there are none).
    pub saturated_after_settle: f64,
    /// Per plant input, the fraction of the samples with `t ≥ settle_time` at which the applied
    /// input sits at its limit (0 for an unlimited input).
    pub saturated_inputs_after_settle: Vec<f64>,
    /// Fraction of samples at which the controller took a closed form's least-squares best
    /// instead of an exact solution ([`crate::Controller::clamped`]).
    pub clamped_fraction: f64,
    /// The chatter index (see the module's documentation): the largest over the commands of the
    /// mean `|ū_n − ū_n−1|` after settling, relative to the command's limit.
    pub chatter: f64,
    /// Mean controller step time (s).
    pub mean_step_seconds: f64,
    /// Largest controller step time (s).
    pub max_step_seconds: f64,
}

/// The chatter index a design may reach after settling (5 % of the actuator's range a sample,
/// on average): twenty times the robot's smooth tracking of the eight, a fortieth of a command
/// switching between its limits every sample.
pub const CHATTER_BOUND: f64 = 0.05;

/// Computes the metrics of a trace sampled with period `period`.
pub fn compute(trace: &Trace, period: f64, settle_time: f64) -> Metrics {
    let mut acc = Accumulator::new(trace, period, settle_time);
    for n in 0..trace.len() {
        acc.push(&trace.sample(n));
    }
    acc.finish()
}

/// [`compute`] a sample at a time, in memory independent of the run's length: feed it the
/// samples of [`crate::harness::simulate_each`] (or of a trace) in order.
#[derive(Clone, Debug)]
pub struct Accumulator {
    m: Metrics,
    period: f64,
    settle_time: f64,
    tracked_index: Vec<usize>,
    limits: Vec<Option<f64>>,
    n: usize,
    previous: Vec<f64>,
    settled: usize,
    settled_saturated: usize,
    at_limit: Vec<usize>,
    saturated: usize,
    clamped: usize,
    step_sum: f64,
    /// Per command: the sum of `|ū_n − ū_n−1|` after settling, its count, the largest
    /// magnitude over the run (the scale of an unlimited command).
    jumps: Vec<(f64, usize, f64)>,
}

impl Accumulator {
    /// An accumulator for the samples of a run described by `trace` (its names, tracked
    /// indices and limits; its samples are not read), sampled with period `period`.
    pub fn new(trace: &Trace, period: f64, settle_time: f64) -> Self {
        let nt = trace.tracked_names.len();
        Accumulator {
            m: Metrics {
                cost: 0.0,
                cost_after_settle: 0.0,
                iae: vec![0.0; nt],
                ise: vec![0.0; nt],
                max_error: 0.0,
                effort: 0.0,
                saturated_fraction: 0.0,
                saturated_after_settle: 0.0,
                saturated_inputs_after_settle: vec![0.0; trace.limits.len()],
                clamped_fraction: 0.0,
                chatter: 0.0,
                mean_step_seconds: 0.0,
                max_step_seconds: 0.0,
            },
            period,
            settle_time,
            tracked_index: trace.tracked_index.clone(),
            limits: trace.limits.clone(),
            n: 0,
            previous: Vec::new(),
            settled: 0,
            settled_saturated: 0,
            at_limit: vec![0; trace.limits.len()],
            saturated: 0,
            clamped: 0,
            step_sum: 0.0,
            jumps: Vec::new(),
        }
    }

    /// Takes the next sample.
    pub fn push(&mut self, s: &Sample<'_>) {
        let m = &mut self.m;
        let mut sq = 0.0;
        for (i, &ti) in self.tracked_index.iter().enumerate() {
            let e = s.reference[i] - s.state[ti];
            sq += e * e;
            m.iae[i] += e.abs() * self.period;
            m.ise[i] += e * e * self.period;
        }
        m.cost += 0.5 * sq;
        let settled = s.time >= self.settle_time;
        if settled {
            m.cost_after_settle += 0.5 * sq;
        }
        m.max_error = m.max_error.max(sq.sqrt());
        if self.n > 0 {
            m.effort += s
                .command
                .iter()
                .zip(&self.previous)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>();
        }
        if self.jumps.is_empty() {
            self.jumps = vec![(0.0, 0, 0.0); s.command.len()];
        }
        for (j, (&c, jump)) in s.command.iter().zip(&mut self.jumps).enumerate() {
            let limit = self.limits.get(j).copied().flatten();
            let clip = |v: f64| limit.map_or(v, |l| v.clamp(-l, l));
            jump.2 = jump.2.max(c.abs());
            if settled && self.n > 0 {
                jump.0 += (clip(c) - clip(self.previous[j])).abs();
                jump.1 += 1;
            }
        }
        if settled {
            self.settled += 1;
            self.settled_saturated += usize::from(s.saturated);
            for (j, l) in self.limits.iter().enumerate() {
                if let Some(l) = *l {
                    self.at_limit[j] += usize::from(s.applied[j].abs() >= l);
                }
            }
        }
        self.saturated += usize::from(s.saturated);
        self.clamped += usize::from(s.clamped);
        self.step_sum += s.step_seconds;
        m.max_step_seconds = m.max_step_seconds.max(s.step_seconds);
        self.previous.clear();
        self.previous.extend_from_slice(s.command);
        self.n += 1;
    }

    /// The metrics of the samples taken.
    pub fn finish(self) -> Metrics {
        let mut m = self.m;
        if self.settled > 0 {
            let share = |count: usize| count as f64 / self.settled as f64;
            m.saturated_after_settle = share(self.settled_saturated);
            for (j, l) in self.limits.iter().enumerate() {
                if l.is_some() {
                    m.saturated_inputs_after_settle[j] = share(self.at_limit[j]);
                }
            }
            // The chatter index: per command, the mean jump after settling over its limit (an
            // unlimited one over its largest magnitude), the largest over the commands.
            let mut worst = 0.0f64;
            for (j, &(sum, count, largest)) in self.jumps.iter().enumerate() {
                let scale = self.limits.get(j).copied().flatten().unwrap_or(largest);
                if !(scale > 0.0 && scale.is_finite()) {
                    continue;
                }
                if count > 0 {
                    worst = worst.max(sum / count as f64 / scale);
                }
            }
            m.chatter = worst;
        }
        if self.n > 0 {
            m.saturated_fraction = self.saturated as f64 / self.n as f64;
            m.clamped_fraction = self.clamped as f64 / self.n as f64;
            m.mean_step_seconds = self.step_sum / self.n as f64;
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_series() {
        let v = |r: &[f64]| r.to_vec();
        let trace = Trace {
            // The tracked states are the plant's 1st and 3rd; the 2nd must not enter the errors.
            state_names: vec!["x".into(), "v".into(), "y".into()],
            tracked_names: vec!["x".into(), "y".into()],
            command_names: vec!["u".into()],
            plant_input_names: vec!["u".into()],
            time: vec![0.0, 0.5, 1.0],
            tracked_index: vec![0, 2],
            states: vec![
                v(&[0.0, 9.0, 0.0]),
                v(&[1.0, 9.0, 1.0]),
                v(&[2.0, 9.0, 2.0]),
            ],
            reference: vec![v(&[3.0, 4.0]), v(&[1.0, 0.0]), v(&[2.0, 2.5])],
            commands: vec![v(&[1.0]), v(&[3.0]), v(&[0.0])],
            applied: vec![v(&[1.0]), v(&[2.0]), v(&[0.0])],
            saturated: vec![false, true, false],
            clamped: vec![true, false, false],
            limits: vec![Some(2.0)],
            step_seconds: vec![1e-6, 3e-6, 2e-6],
        };
        // errors: (3,4), (0,−1), (0,0.5)
        let m = compute(&trace, 0.5, 0.5);
        assert_eq!(m.clamped_fraction, 1.0 / 3.0);
        assert_eq!(m.cost, 0.5 * (25.0 + 1.0 + 0.25));
        assert_eq!(m.cost_after_settle, 0.5 * (1.0 + 0.25));
        assert_eq!(m.iae, vec![3.0 * 0.5, (4.0 + 1.0 + 0.5) * 0.5]);
        assert_eq!(m.ise, vec![9.0 * 0.5, (16.0 + 1.0 + 0.25) * 0.5]);
        assert_eq!(m.max_error, 5.0);
        assert_eq!(m.effort, 4.0 + 9.0);
        assert!((m.saturated_fraction - 1.0 / 3.0).abs() < 1e-15);
        // After settling (t ≥ 0.5): samples 1 and 2, the first saturated.
        assert_eq!(m.saturated_after_settle, 0.5);
        assert_eq!(m.saturated_inputs_after_settle, vec![0.5]);
        // Commands clipped to ±2: 1, 2, 0; after settling |2 − 1| and |0 − 2|, mean 1.5, over 2.
        assert_eq!(m.chatter, 0.75);
        assert!((m.mean_step_seconds - 2e-6).abs() < 1e-18);
        assert_eq!(m.max_step_seconds, 3e-6);
    }
}
