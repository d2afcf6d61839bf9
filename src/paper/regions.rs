//! The stable gains of the shipped designs on their own models: for each design, the uniform
//! gains `k` (every state the same) whose closed loop, linearised about a straight line, is
//! stable, and the gain of the smallest spectral radius.

use super::*;
use labc_codegen::interpret::IntegralSettings;
use labc_codegen::stability::{ClosedLoop, Nominal, Settings, Verdict};
use labc_core::Extrapolation;
use labc_models::{
    PioneerContinuous, PioneerDynamic, PioneerDynamicContinuous, PioneerExact,
    PioneerKinematicIntegral, PioneerTrapezoidal, Vessel,
};

/// The speed (m/s) of the straight line the regions are linearised about, along the x axis.
pub const REGION_SPEED: f64 = 0.3;

/// The sampling period (s) of the regions.
pub const REGION_PERIOD: f64 = 0.1;

/// One design's stable uniform gains.
#[derive(Clone, Debug, PartialEq)]
pub struct GainRegion {
    /// The design.
    pub design: String,
    /// The gains tried, in increasing order.
    pub gains: Vec<f64>,
    /// ρ at each gain (infinite where the loop could not be built).
    pub rho: Vec<f64>,
    /// Whether the gains are rates (a continuous-time design, in 1/s) rather than discrete gains.
    pub continuous: bool,
}

impl GainRegion {
    /// The intervals of gains with a stable loop, as text (`none` without one).
    pub fn intervals(&self) -> String {
        let stable: Vec<bool> = self
            .rho
            .iter()
            .map(|&r| Verdict::of(r) == Verdict::Stable)
            .collect();
        let unit = if self.continuous { " 1/s" } else { "" };
        let mut out = Vec::new();
        let mut start = None;
        for (i, &s) in stable.iter().enumerate() {
            let end = i + 1 == stable.len();
            match (s, start) {
                (true, None) if end => out.push(format!("{:.2}", self.gains[i])),
                (true, None) => start = Some(i),
                (true, Some(a)) if end => {
                    out.push(format!("[{:.2}, {:.2}]", self.gains[a], self.gains[i]));
                }
                (false, Some(a)) => {
                    out.push(format!("[{:.2}, {:.2}]", self.gains[a], self.gains[i - 1]));
                    start = None;
                }
                _ => {}
            }
        }
        if out.is_empty() {
            "none".into()
        } else {
            format!("{}{unit}", out.join(" ∪ "))
        }
    }

    /// The smallest ρ and the gain it is at (the first of equal ones).
    pub fn best(&self) -> (f64, f64) {
        self.rho
            .iter()
            .zip(&self.gains)
            .fold((f64::INFINITY, f64::NAN), |best, (&r, &k)| {
                if r < best.0 {
                    (r, k)
                } else {
                    best
                }
            })
    }
}

/// A design of the table: its name, declaration, parameters, extrapolation, whether it is in
/// continuous time, and its integral gain.
struct RegionDesign {
    name: &'static str,
    declaration: &'static str,
    params: Vec<f64>,
    extrapolation: Option<Extrapolation>,
    continuous: bool,
    integral: Option<f64>,
}

/// The designs of the table: the paper's C1–C5, the Euler designs of the dynamic robot and of
/// the vessel, and the lag rover of `scenarios/plants/rover.rs`.
fn designs() -> Vec<RegionDesign> {
    let dynamic = labc_models::DynamicPreset::default()
        .model()
        .param_values()
        .to_vec();
    let d =
        |name, declaration, params: &Vec<f64>, extrapolation, continuous, integral| RegionDesign {
            name,
            declaration,
            params: params.clone(),
            extrapolation,
            continuous,
            integral,
        };
    let none = Vec::new();
    let (zero, first) = (Some(Extrapolation::Zero), Some(Extrapolation::First));
    #[rustfmt::skip]
    let v = vec![
        d("C1 (continuous)", PioneerContinuous::LABC_DECLARATION, &none, None, true, None),
        d("C2, zero extrapolation", PioneerKinematic::LABC_DECLARATION, &none, zero, false, None),
        d("C2, first-order extrapolation", PioneerKinematic::LABC_DECLARATION, &none, first, false, None),
        d("C2 with integral action, K_I = 0.1", PioneerKinematicIntegral::LABC_DECLARATION, &none, None, false, Some(0.1)),
        d("C3 (trapezoidal, command held)", PioneerTrapezoidal::LABC_DECLARATION, &none, None, false, None),
        d("C4 (dynamic, continuous)", PioneerDynamicContinuous::LABC_DECLARATION, &dynamic, None, true, None),
        d("C5 (exact map, K_I = 0.1)", PioneerExact::LABC_DECLARATION, &none, None, false, Some(0.1)),
        d("dynamic Pioneer, Euler, zero extrapolation", PioneerDynamic::LABC_DECLARATION, &dynamic, zero, false, None),
        d("dynamic Pioneer, Euler, first-order", PioneerDynamic::LABC_DECLARATION, &dynamic, first, false, None),
        d("vessel, Euler, first-order", Vessel::LABC_DECLARATION, &Vessel::NOMINAL.param_values().to_vec(), first, false, None),
        d("lag rover (scenarios/plants/rover.rs), first-order", include_str!("../../scenarios/plants/rover.rs"), &vec![0.3], first, false, None),
    ];
    v
}

/// ρ of every design of the table at uniform gains: `0, 0.01, …, 0.99` in discrete time,
/// `0.2, 0.4, …, 20` 1/s in continuous time, about a straight line at [`REGION_SPEED`] with
/// `T =` [`REGION_PERIOD`]. The designs are analysed in parallel; the result does not depend on
/// the order they finish in. The table depends on nothing but the shipped designs, so it is
/// computed once per process (the first call) and every later call returns a copy: each
/// report, whatever its options, holds the same table.
///
/// # Errors
/// A design that does not derive (a programming error in the shipped designs).
pub fn stable_gain_regions() -> Result<Vec<GainRegion>, RegionError> {
    static TABLE: std::sync::OnceLock<Result<Vec<GainRegion>, RegionError>> =
        std::sync::OnceLock::new();
    TABLE.get_or_init(compute_regions).clone()
}

/// [`stable_gain_regions`]'s table, computed.
fn compute_regions() -> Result<Vec<GainRegion>, RegionError> {
    let nominal = Nominal::Line {
        speed: REGION_SPEED,
        heading: 0.0,
    };
    designs()
        .into_par_iter()
        .map(|design| {
            let d =
                labc_codegen::derive_source(design.declaration, None).map_err(|e| RegionError {
                    design: design.name,
                    error: Some(e),
                })?;
            let program = &d
                .controller
                .as_ref()
                .ok_or(RegionError {
                    design: design.name,
                    error: None,
                })?
                .program;
            let (ng, ni) = (program.gain_states.len(), program.integrators.len());
            let gains: Vec<f64> = if design.continuous {
                (1..=100).map(|i| 0.2 * f64::from(i)).collect()
            } else {
                (0..=99).map(|i| 0.01 * f64::from(i)).collect()
            };
            let rho = gains
                .iter()
                .map(|&k| {
                    let settings = Settings {
                        params: design.params.clone(),
                        gains: vec![k; ng],
                        period: REGION_PERIOD,
                        extrapolation: design.extrapolation,
                        integral: design
                            .integral
                            .map(|ki| IntegralSettings::new(vec![ki; ni])),
                        on_flow: false,
                    };
                    ClosedLoop::new(&d, &settings)
                        .and_then(|mut cl| cl.spectral_radius(&nominal))
                        .unwrap_or(f64::INFINITY)
                })
                .collect();
            Ok(GainRegion {
                design: design.name.to_string(),
                gains,
                rho,
                continuous: design.continuous,
            })
        })
        .collect()
}

/// A design of [`stable_gain_regions`]'s table that does not derive a controller.
#[derive(Clone, Debug, PartialEq)]
pub struct RegionError {
    /// The design's name in the table.
    pub design: &'static str,
    /// Why its declaration does not derive; `None` when it derives but has no controller.
    pub error: Option<labc_codegen::EmitError>,
}

impl std::fmt::Display for RegionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.error {
            Some(e) => write!(f, "{}: {e}", self.design),
            None => write!(f, "{}: no controller", self.design),
        }
    }
}

impl std::error::Error for RegionError {}

/// The table of [`stable_gain_regions`] in Markdown.
pub fn regions_table(regions: &[GainRegion]) -> String {
    let mut s = String::from(
        "| design | uniform gains k with ρ < 1 | smallest ρ (at k) |\n|---|---|---:|\n",
    );
    for r in regions {
        let (rho, k) = r.best();
        // Where no gain is stable the smallest ρ is often flat (a mode at −1 at every gain):
        // only its value is shown, not the gain it happens to be least at.
        let at = if Verdict::of(rho) == Verdict::Stable {
            format!(" ({k:.2})")
        } else {
            String::new()
        };
        writeln!(s, "| {} | {} | {rho:.3}{at} |", r.design, r.intervals()).expect("a String");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn region(rho: &[f64]) -> GainRegion {
        GainRegion {
            design: "d".into(),
            gains: (0..rho.len()).map(|i| 0.1 * i as f64).collect(),
            rho: rho.to_vec(),
            continuous: false,
        }
    }

    #[test]
    fn intervals_are_the_runs_of_stable_gains() {
        assert_eq!(
            region(&[2.0, 0.5, 0.6, 1.0, 0.7]).intervals(),
            "[0.10, 0.20] ∪ 0.40"
        );
        assert_eq!(region(&[0.5, 0.6]).intervals(), "[0.00, 0.10]");
        assert_eq!(region(&[1.0, 1.2]).intervals(), "none");
        assert_eq!(region(&[1.0, 0.3, 0.3]).best(), (0.3, 0.1));
        let mut r = region(&[0.9]);
        r.continuous = true;
        assert_eq!(r.intervals(), "0.00 1/s");
    }
}
