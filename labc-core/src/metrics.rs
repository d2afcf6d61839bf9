//! Tracking metrics of a trace: the paper's cost (45), IAE and ISE per axis, maximum error,
//! control effort, saturated fraction and compute time.

use crate::harness::Trace;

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
    /// Mean controller step time (s).
    pub mean_step_seconds: f64,
    /// Largest controller step time (s).
    pub max_step_seconds: f64,
}

/// Computes the metrics of a trace sampled with period `period`.
pub fn compute(trace: &Trace, period: f64, settle_time: f64) -> Metrics {
    let nt = trace.tracked_names.len();
    let mut m = Metrics {
        cost: 0.0,
        cost_after_settle: 0.0,
        iae: vec![0.0; nt],
        ise: vec![0.0; nt],
        max_error: 0.0,
        effort: 0.0,
        saturated_fraction: 0.0,
        mean_step_seconds: 0.0,
        max_step_seconds: 0.0,
    };
    let n = trace.time.len();
    for k in 0..n {
        let mut sq = 0.0;
        for i in 0..nt {
            let e = trace.reference[k][i] - trace.states[k][trace.tracked_index[i]];
            sq += e * e;
            m.iae[i] += e.abs() * period;
            m.ise[i] += e * e * period;
        }
        m.cost += 0.5 * sq;
        if trace.time[k] >= settle_time {
            m.cost_after_settle += 0.5 * sq;
        }
        m.max_error = m.max_error.max(sq.sqrt());
        if k > 0 {
            m.effort += trace.commands[k]
                .iter()
                .zip(&trace.commands[k - 1])
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>();
        }
    }
    if n > 0 {
        m.saturated_fraction = trace.saturated.iter().filter(|s| **s).count() as f64 / n as f64;
        m.mean_step_seconds = trace.step_seconds.iter().sum::<f64>() / n as f64;
        m.max_step_seconds = trace.step_seconds.iter().copied().fold(0.0, f64::max);
    }
    m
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
            step_seconds: vec![1e-6, 3e-6, 2e-6],
        };
        // errors: (3,4), (0,−1), (0,0.5)
        let m = compute(&trace, 0.5, 0.5);
        assert_eq!(m.cost, 0.5 * (25.0 + 1.0 + 0.25));
        assert_eq!(m.cost_after_settle, 0.5 * (1.0 + 0.25));
        assert_eq!(m.iae, vec![3.0 * 0.5, (4.0 + 1.0 + 0.5) * 0.5]);
        assert_eq!(m.ise, vec![9.0 * 0.5, (16.0 + 1.0 + 0.25) * 0.5]);
        assert_eq!(m.max_error, 5.0);
        assert_eq!(m.effort, 4.0 + 9.0);
        assert!((m.saturated_fraction - 1.0 / 3.0).abs() < 1e-15);
        assert!((m.mean_step_seconds - 2e-6).abs() < 1e-18);
        assert_eq!(m.max_step_seconds, 3e-6);
    }
}
