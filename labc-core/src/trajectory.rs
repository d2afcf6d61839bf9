//! Reference trajectories with exact first and second derivatives: the paper's eight and
//! disturbed sine, circle, line, Bernoulli lemniscate, and samples from a user's CSV file
//! (interpolated by a natural cubic spline).

use crate::jet::Jet;
use std::fmt;
#[cfg(feature = "csv")]
use std::path::Path;

/// A reference `z_ref(t)` for the tracked states, with derivatives.
pub trait Trajectory {
    /// Number of components (the number of tracked states it serves).
    fn dim(&self) -> usize;
    /// Writes `z_ref(t)`, `ż_ref(t)` and `z̈_ref(t)`.
    ///
    /// # Panics
    /// When a slice's length is not [`Trajectory::dim`].
    fn sample(&self, t: f64, pos: &mut [f64], vel: &mut [f64], acc: &mut [f64]);
}

/// The reference parameters of the paper's experiments (the eight and the sine of its §6.1 and §6.2).
pub mod paper {
    /// Centre of the eight.
    pub const EIGHT_CENTER: [f64; 2] = [1.0, -1.0];
    /// Amplitudes `(ax, ay)` of the eight.
    pub const EIGHT_AMPLITUDE: [f64; 2] = [2.0, 1.0];
    /// ω of the eight, 2π/60 rad/s (one lap a minute).
    pub const EIGHT_OMEGA: f64 = std::f64::consts::TAU / 60.0;
    /// Start `(x0, y0)` of the sine.
    pub const SINE_START: [f64; 2] = [1.0, 1.0];
    /// Forward speed of the sine (m/s).
    pub const SINE_SPEED: f64 = 0.5;
    /// Amplitude of the sine (m).
    pub const SINE_AMPLITUDE: f64 = 1.0;
    /// ω of the sine (rad/s).
    pub const SINE_OMEGA: f64 = 0.3;
}

/// Planar reference curves `(x_ref(t), y_ref(t))`.
#[derive(Clone, Debug, PartialEq)]
pub enum Planar {
    /// `x = cx + ax sin(ω t)`, `y = cy + ay sin(2 ω t)` (the paper's eight: centre (1, −1),
    /// ax = 2, ay = 1, ω = 2π/60).
    Eight {
        /// Centre.
        center: [f64; 2],
        /// Amplitudes `(ax, ay)`.
        amplitude: [f64; 2],
        /// ω in rad/s.
        omega: f64,
    },
    /// `x = x0 + vx t`, `y = y0 + a sin(ω t)` (the paper's sine: (1, 1), vx = 0.5, a = 1, ω = 0.3).
    Sine {
        /// Start `(x0, y0)`.
        start: [f64; 2],
        /// Forward speed `vx`.
        speed: f64,
        /// Amplitude `a`.
        amplitude: f64,
        /// ω in rad/s.
        omega: f64,
    },
    /// `x = cx + r cos(ω t + φ)`, `y = cy + r sin(ω t + φ)`.
    Circle {
        /// Centre.
        center: [f64; 2],
        /// Radius.
        radius: f64,
        /// ω in rad/s (negative turns clockwise).
        omega: f64,
        /// Phase φ.
        phase: f64,
    },
    /// `x = x0 + vx t`, `y = y0 + vy t`.
    Line {
        /// Start.
        start: [f64; 2],
        /// Velocity.
        velocity: [f64; 2],
    },
    /// Lemniscate of Bernoulli: `x = cx + a cos s / (1 + sin² s)`,
    /// `y = cy + a sin s cos s / (1 + sin² s)`, `s = ω t`.
    Lemniscate {
        /// Centre.
        center: [f64; 2],
        /// Half-width `a`.
        size: f64,
        /// ω in rad/s.
        omega: f64,
    },
}

impl Planar {
    /// The paper's eight-shaped reference: `x = 1 + 2 sin(ωt)`, `y = −1 + sin(2ωt)`, ω = 2π/60.
    pub fn paper_eight() -> Self {
        Planar::Eight {
            center: paper::EIGHT_CENTER,
            amplitude: paper::EIGHT_AMPLITUDE,
            omega: paper::EIGHT_OMEGA,
        }
    }

    /// The paper's sinusoidal reference: `x = 1 + 0.5 t`, `y = 1 + sin(0.3 t)`.
    pub fn paper_sine() -> Self {
        Planar::Sine {
            start: paper::SINE_START,
            speed: paper::SINE_SPEED,
            amplitude: paper::SINE_AMPLITUDE,
            omega: paper::SINE_OMEGA,
        }
    }

    /// The curve as jets in `t`.
    pub fn jet(&self, t: f64) -> [Jet; 2] {
        let t = Jet::time(t);
        match *self {
            Planar::Eight {
                center,
                amplitude,
                omega,
            } => [
                amplitude[0] * (omega * t).sin() + center[0],
                amplitude[1] * (2.0 * omega * t).sin() + center[1],
            ],
            Planar::Sine {
                start,
                speed,
                amplitude,
                omega,
            } => [
                speed * t + start[0],
                amplitude * (omega * t).sin() + start[1],
            ],
            Planar::Circle {
                center,
                radius,
                omega,
                phase,
            } => {
                let a = omega * t + phase;
                [radius * a.cos() + center[0], radius * a.sin() + center[1]]
            }
            Planar::Line { start, velocity } => {
                [velocity[0] * t + start[0], velocity[1] * t + start[1]]
            }
            Planar::Lemniscate {
                center,
                size,
                omega,
            } => {
                let s = omega * t;
                let (sn, cs) = (s.sin(), s.cos());
                let den = sn * sn + 1.0;
                [
                    (size * cs) / den + center[0],
                    (size * (sn * cs)) / den + center[1],
                ]
            }
        }
    }
}

impl Trajectory for Planar {
    fn dim(&self) -> usize {
        2
    }

    fn sample(&self, t: f64, pos: &mut [f64], vel: &mut [f64], acc: &mut [f64]) {
        let j = self.jet(t);
        for i in 0..2 {
            pos[i] = j[i].v;
            vel[i] = j[i].d;
            acc[i] = j[i].dd;
        }
    }
}

/// A reference read from samples: a natural cubic spline through `(t_k, z_k)` per column, held
/// constant (zero derivatives) outside the sampled interval.
#[derive(Clone, Debug, PartialEq)]
pub struct Sampled {
    /// Column names (after `t`).
    pub names: Vec<String>,
    t: Vec<f64>,
    /// Per column: values and spline second derivatives at the knots.
    columns: Vec<(Vec<f64>, Vec<f64>)>,
}

/// A sampled reference could not be built.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledError(pub String);

impl fmt::Display for SampledError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SampledError {}

impl Sampled {
    /// Builds the spline from strictly increasing, finite times and finite values.
    ///
    /// # Errors
    /// Fewer than 2 samples, non-increasing or non-finite times, non-finite values, or a column
    /// whose length differs from the times'.
    pub fn new(
        names: Vec<String>,
        t: Vec<f64>,
        values: Vec<Vec<f64>>,
    ) -> Result<Self, SampledError> {
        if t.len() < 2 {
            return Err(SampledError(format!(
                "a sampled reference needs at least 2 samples, found {}",
                t.len()
            )));
        }
        for (k, w) in t.windows(2).enumerate() {
            if !(w[0].is_finite() && w[1].is_finite() && w[1] > w[0]) {
                return Err(SampledError(format!(
                    "times must be finite and strictly increasing: sample {} has t = {} after t = {}",
                    k + 2,
                    w[1],
                    w[0]
                )));
            }
        }
        if names.len() != values.len() {
            return Err(SampledError("one name per column is needed".into()));
        }
        let mut columns = Vec::new();
        for (name, col) in names.iter().zip(values) {
            if col.len() != t.len() {
                return Err(SampledError(format!(
                    "column `{name}` has {} values for {} times",
                    col.len(),
                    t.len()
                )));
            }
            if let Some(k) = col.iter().position(|v| !v.is_finite()) {
                return Err(SampledError(format!(
                    "column `{name}` sample {} is not finite",
                    k + 1
                )));
            }
            let m = natural_spline(&t, &col);
            columns.push((col, m));
        }
        Ok(Sampled { names, t, columns })
    }

    /// The first and the last sample time: outside them the reference is held at its end
    /// values.
    pub fn span(&self) -> (f64, f64) {
        (self.t[0], self.t[self.t.len() - 1])
    }

    /// Reads `t,<name>,…` columns from a CSV file with a header row (feature `csv`).
    ///
    /// # Errors
    /// The file cannot be read, has no `t` column first, a cell is not a number, or
    /// [`Sampled::new`] rejects the samples. Messages name the file, row and column.
    #[cfg(feature = "csv")]
    pub fn from_csv(path: &Path) -> Result<Self, SampledError> {
        let ctx = |e: String| SampledError(format!("{}: {e}", path.display()));
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_path(path)
            .map_err(|e| ctx(e.to_string()))?;
        let headers: Vec<String> = rdr
            .headers()
            .map_err(|e| ctx(e.to_string()))?
            .iter()
            .map(str::to_string)
            .collect();
        if headers.first().map(String::as_str) != Some("t") || headers.len() < 2 {
            return Err(ctx(
                "the header must be `t` followed by one column per tracked state".into(),
            ));
        }
        let mut t = Vec::new();
        let mut values = vec![Vec::new(); headers.len() - 1];
        for (row, rec) in rdr.records().enumerate() {
            let rec = rec.map_err(|e| ctx(e.to_string()))?;
            for (col, cell) in rec.iter().enumerate() {
                let v: f64 = cell.parse().map_err(|_| {
                    ctx(format!(
                        "row {}, column `{}`: `{cell}` is not a number",
                        row + 2,
                        headers[col]
                    ))
                })?;
                if col == 0 {
                    t.push(v);
                } else {
                    values[col - 1].push(v);
                }
            }
        }
        Sampled::new(headers[1..].to_vec(), t, values).map_err(|e| ctx(e.0))
    }
}

/// Second derivatives of the natural cubic spline through `(t, y)` (Thomas algorithm).
fn natural_spline(t: &[f64], y: &[f64]) -> Vec<f64> {
    let n = t.len();
    let mut m = vec![0.0; n];
    if n < 3 {
        return m;
    }
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    for i in 1..n - 1 {
        let h0 = t[i] - t[i - 1];
        let h1 = t[i + 1] - t[i];
        let a = h0;
        let b = 2.0 * (h0 + h1);
        let cc = h1;
        let r = 6.0 * ((y[i + 1] - y[i]) / h1 - (y[i] - y[i - 1]) / h0);
        let denom = b - a * c[i - 1];
        c[i] = cc / denom;
        d[i] = (r - a * d[i - 1]) / denom;
    }
    for i in (1..n - 1).rev() {
        m[i] = d[i] - c[i] * m[i + 1];
    }
    m
}

impl Trajectory for Sampled {
    fn dim(&self) -> usize {
        self.columns.len()
    }

    fn sample(&self, t: f64, pos: &mut [f64], vel: &mut [f64], acc: &mut [f64]) {
        let n = self.t.len();
        for (i, (y, m)) in self.columns.iter().enumerate() {
            if t <= self.t[0] || t >= self.t[n - 1] {
                pos[i] = if t <= self.t[0] { y[0] } else { y[n - 1] };
                vel[i] = 0.0;
                acc[i] = 0.0;
                continue;
            }
            let k = self.t.partition_point(|&tk| tk <= t) - 1;
            let h = self.t[k + 1] - self.t[k];
            let a = (self.t[k + 1] - t) / h;
            let b = (t - self.t[k]) / h;
            pos[i] = a * y[k]
                + b * y[k + 1]
                + ((a * a * a - a) * m[k] + (b * b * b - b) * m[k + 1]) * h * h / 6.0;
            vel[i] = (y[k + 1] - y[k]) / h
                + (-(3.0 * a * a - 1.0) * m[k] + (3.0 * b * b - 1.0) * m[k + 1]) * h / 6.0;
            acc[i] = a * m[k] + b * m[k + 1];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives(traj: &dyn Trajectory, t: f64) {
        let n = traj.dim();
        let (mut p, mut v, mut a) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let (mut pp, mut pm) = (vec![0.0; n], vec![0.0; n]);
        let (mut vp, mut vm) = (vec![0.0; n], vec![0.0; n]);
        let mut scratch = vec![0.0; n];
        let h = 1e-5;
        traj.sample(t, &mut p, &mut v, &mut a);
        traj.sample(t + h, &mut pp, &mut vp, &mut scratch);
        traj.sample(t - h, &mut pm, &mut vm, &mut scratch);
        for i in 0..n {
            assert!(
                (v[i] - (pp[i] - pm[i]) / (2.0 * h)).abs() < 1e-6,
                "velocity {i} at {t}"
            );
            assert!(
                (a[i] - (vp[i] - vm[i]) / (2.0 * h)).abs() < 1e-5,
                "acceleration {i} at {t}"
            );
        }
    }

    #[test]
    fn planar_derivatives_match_finite_differences() {
        let all = [
            Planar::paper_eight(),
            Planar::paper_sine(),
            Planar::Circle {
                center: [1.0, 2.0],
                radius: 1.5,
                omega: 0.4,
                phase: 0.3,
            },
            Planar::Line {
                start: [0.0, 1.0],
                velocity: [0.3, -0.2],
            },
            Planar::Lemniscate {
                center: [0.0, 0.0],
                size: 2.0,
                omega: 0.2,
            },
        ];
        for traj in &all {
            for t in [0.0, 1.3, 17.2, 44.0] {
                check_derivatives(traj, t);
            }
        }
        let mut p = [0.0; 2];
        let (mut v, mut a) = ([0.0; 2], [0.0; 2]);
        Planar::paper_eight().sample(0.0, &mut p, &mut v, &mut a);
        assert_eq!(p, [1.0, -1.0]);
    }

    #[test]
    fn spline_reproduces_a_line_exactly_and_a_sine_closely() {
        let t: Vec<f64> = (0..=50).map(|k| k as f64 * 0.2).collect();
        let line: Vec<f64> = t.iter().map(|&t| 1.0 + 0.5 * t).collect();
        let sine: Vec<f64> = t.iter().map(|&t| t.sin()).collect();
        let s = Sampled::new(vec!["x".into(), "y".into()], t, vec![line, sine]).unwrap();
        let (mut p, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        s.sample(3.33, &mut p, &mut v, &mut a);
        assert!(
            (p[0] - (1.0 + 0.5 * 3.33)).abs() < 1e-12
                && (v[0] - 0.5).abs() < 1e-12
                && a[0].abs() < 1e-10
        );
        assert!((p[1] - 3.33f64.sin()).abs() < 1e-4 && (v[1] - 3.33f64.cos()).abs() < 1e-3);
        check_derivatives(&s, 4.51);
    }

    #[test]
    fn sampled_rejects_bad_input() {
        assert!(Sampled::new(vec!["x".into()], vec![0.0], vec![vec![1.0]]).is_err());
        assert!(Sampled::new(vec!["x".into()], vec![0.0, 0.0], vec![vec![1.0, 2.0]]).is_err());
        assert!(Sampled::new(vec!["x".into()], vec![0.0, 1.0], vec![vec![1.0, f64::NAN]]).is_err());
        assert!(Sampled::new(vec!["x".into()], vec![0.0, 1.0], vec![vec![1.0]]).is_err());
    }
}
