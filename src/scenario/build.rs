//! Building a controller of a scenario file: constrained or not, a built-in kind or a design
//! declared in a file, and a LABC design's stability on its own model.

use super::*;

/// Builds the `n`-th controller of a scenario file, constrained when it says so (with its
/// constraints).
pub(super) fn build_controller(
    spec: &ControllerSpec,
    n: usize,
    t: f64,
    path: &Path,
) -> Result<(Box<dyn Controller + Send>, Option<InputConstraints>), ScenarioError> {
    let mut c = build_unconstrained(spec, n, t, path)?;
    if let Some(bounds) = spec.labc().and_then(|(l, _)| l.reference_bounds.as_ref()) {
        let names = c.decided_names();
        let err = |msg: String| {
            ScenarioError(format!(
                "{}: `controller[{n}].reference_bounds`: {msg}",
                path.display()
            ))
        };
        let (mut lower, mut upper) = (
            vec![f64::NEG_INFINITY; names.len()],
            vec![f64::INFINITY; names.len()],
        );
        for (name, &b) in bounds {
            let i = names.iter().position(|x| x == name).ok_or_else(|| {
                err(format!(
                    "`{name}` is not a decided reference; they are: {}",
                    if names.is_empty() {
                        "(none)".to_string()
                    } else {
                        names.join(", ")
                    }
                ))
            })?;
            if b.is_nan() || b <= 0.0 {
                return Err(err(format!(
                    "bound of `{name}` is {b}; it must be positive"
                )));
            }
            lower[i] = -b;
            upper[i] = b;
        }
        c.set_reference_bounds(&lower, &upper)
            .map_err(|e| err(e.to_string()))?;
    }
    let Some(cs) = spec.labc().and_then(|(l, _)| l.constraints.as_ref()) else {
        return Ok((c, None));
    };
    let err = |msg: String| {
        ScenarioError(format!(
            "{}: `controller[{n}].constraints`: {msg}",
            path.display()
        ))
    };
    let ic = cs.constraints(c.input_names()).map_err(err)?;
    let constrained =
        Constrained::new(c, ic.clone(), cs.fallback()).map_err(|e| err(e.to_string()))?;
    Ok((Box::new(constrained), Some(ic)))
}

/// The plant's limits as constraints on commands named `names` (by position), for the summary's
/// largest violation of controllers that have no constraints of their own.
pub(super) fn plant_limits(names: &[&str], limits: &[Option<f64>]) -> InputConstraints {
    let mut c = InputConstraints::none(names.len());
    for (i, l) in limits.iter().enumerate().take(names.len()) {
        if let Some(l) = l {
            c.lower[i] = -l;
            c.upper[i] = *l;
        }
    }
    c
}

/// The largest violation of `c` by the commands (0 when every command meets it; rate limits
/// against the previous command).
pub(super) fn max_violation(c: &InputConstraints, commands: &[Vec<f64>]) -> f64 {
    let mut worst = 0.0f64;
    let mut prev: Option<&[f64]> = None;
    for u in commands {
        worst = worst.max(c.violation(u, prev));
        prev = Some(u);
    }
    worst
}

/// Builds the `n`-th controller of a scenario file, before its constraints.
pub(super) fn build_unconstrained(
    spec: &ControllerSpec,
    n: usize,
    t: f64,
    path: &Path,
) -> Result<Box<dyn Controller + Send>, ScenarioError> {
    let err = |key: &str, msg: String| {
        ScenarioError(format!(
            "{}: `controller[{n}].{key}`: {msg}",
            path.display()
        ))
    };
    let gains = |m: String| err("gains", m);
    if let Some((l, _)) = spec.labc() {
        l.no_extrapolation(spec.extrapolates())
            .map_err(|m| err("extrapolation", m))?;
        let integral = matches!(spec, ControllerSpec::Labc(_))
            || spec.builtin().is_some_and(|(_, k)| k.integral);
        if !integral {
            l.no_integral().map_err(|m| err("integral", m))?;
        }
        match (&l.model, spec) {
            (None, ControllerSpec::Labc(_)) => {
                return Err(err(
                    "model",
                    "missing: a `labc` controller names its model, `model = { file = \"plants/rover.rs\", name = \"Rover\", params = { … } }`".into(),
                ))
            }
            (Some(_), ControllerSpec::Labc(_)) | (None, _) => {}
            (Some(_), _) => {
                return Err(err(
                    "model",
                    "only `kind = \"labc\"` controllers take a model from a file; the built-in kinds have their own".into(),
                ))
            }
        }
    }
    Ok(match spec {
        ControllerSpec::Labc(l) => {
            Box::new(file_controller(spec, l, t, path).map_err(|(k, m)| err(k, m))?)
        }
        ControllerSpec::Kanayama { kx, ky, ktheta, .. } => {
            let d = KanayamaGains::default();
            let g = KanayamaGains {
                kx: kx.unwrap_or(d.kx),
                ky: ky.unwrap_or(d.ky),
                ktheta: ktheta.unwrap_or(d.ktheta),
            };
            Box::new(Kanayama::new(g, t).map_err(|e| err("gains", e.to_string()))?)
        }
        ControllerSpec::PointAhead { k, l, a, .. } => {
            let d = PointAheadGains::default();
            let g = PointAheadGains {
                k: k.unwrap_or(d.k),
                l: l.unwrap_or(d.l),
                a: a.unwrap_or(d.a),
            };
            Box::new(PointAhead::new(g, t).map_err(|e| err("gains", e.to_string()))?)
        }
        ControllerSpec::Vfo { kp, kpsi, .. } => {
            let d = VfoGains::default();
            let g = VfoGains {
                kp: kp.unwrap_or(d.kp),
                kpsi: kpsi.unwrap_or(d.kpsi),
            };
            Box::new(Vfo::new(g, t).map_err(|e| err("gains", e.to_string()))?)
        }
        ControllerSpec::LosPid { .. } => Box::new(
            LosPid::new(Vessel::NOMINAL, spec.los_gains(), t)
                .map_err(|e| err("gains", e.to_string()))?,
        ),
        // The built-in LABC kinds: one table.
        other => {
            let (l, k) = other
                .builtin()
                .ok_or_else(|| err("kind", "not a controller kind".into()))?;
            k.build(l, t).map_err(gains)?
        }
    })
}

/// A LABC controller's design as a declaration: its model, the parameters in declaration
/// order, the gains in the design's order and the integral gains (`K_I` per integrator, window,
/// limit, β) when the entry sets integral action.
pub(super) struct Design {
    pub(super) model: crate::interpreted::SourceModel,
    pub(super) params: Vec<f64>,
    pub(super) gains: Vec<f64>,
    pub(super) integral: Option<labc_codegen::interpret::IntegralSettings>,
}

impl Design {
    /// The design of a LABC entry: a built-in kind's declaration (`LABC_DECLARATION`) with the
    /// parameters it is built with, or a `kind = "labc"` entry's model read from its file.
    /// Errors name the key.
    pub(super) fn of(spec: &ControllerSpec, path: &Path) -> Result<Self, (&'static str, String)> {
        let (l, _) = spec
            .labc()
            .ok_or(("kind", "not a LABC controller".to_string()))?;
        let builtin = |decl: &str, params: Vec<f64>| {
            crate::interpreted::SourceModel::parse(decl, "(declaration)", None)
                .map(|m| (m, params))
                .map_err(|e| ("kind", e.to_string()))
        };
        let (model, params) = match spec.builtin() {
            Some((l, k)) => builtin(k.declaration(l), k.params())?,
            None => {
                let f = l.model.as_ref().ok_or(("model", "missing".to_string()))?;
                let m = f.load(path).map_err(|e| ("model", e))?;
                let p = m
                    .params_by_name(&f.params)
                    .map_err(|e| ("model.params", e.to_string()))?;
                (m, p)
            }
        };
        let names = model.gain_names().map_err(|e| ("model", e.to_string()))?;
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let gains = l.gains_vec(&names).map_err(|e| ("gains", e))?;
        let integral = match &l.integral {
            None => None,
            Some(i) => {
                let program = model
                    .code()
                    .expect("gain_names checked the design")
                    .program();
                if program.integrators.is_empty() {
                    return Err((
                        "integral",
                        format!(
                            "model `{}` declares no integral action (`integral = …` in its declaration)",
                            model.name()
                        ),
                    ));
                }
                if program.integral_order != 1 {
                    return Err((
                        "integral",
                        format!(
                            "the design has integral action of order {}; scenario files set first-order integral gains only",
                            program.integral_order
                        ),
                    ));
                }
                let (ki, window, limit, back_calculation) = i.values();
                Some(labc_codegen::interpret::IntegralSettings {
                    ki: vec![ki; program.integrators.len()],
                    window,
                    limit,
                    back_calculation,
                })
            }
        };
        Ok(Design {
            model,
            params,
            gains,
            integral,
        })
    }
}

/// The controller of a `kind = "labc"` entry: its model read from the file, its gains by the
/// design's state names, the extrapolation where the design extrapolates, and integral action
/// where it has it. Errors name the key.
pub(super) fn file_controller(
    spec: &ControllerSpec,
    l: &LabcSpec,
    t: f64,
    path: &Path,
) -> Result<crate::interpreted::InterpretedController, (&'static str, String)> {
    let d = Design::of(spec, path)?;
    let program = d.model.code().expect("a design").program();
    l.no_extrapolation(program.extrapolates())
        .map_err(|e| ("extrapolation", e))?;
    let order = l.extrapolation.map(ExtrapolationName::order);
    let mut c = d
        .model
        .controller(&d.params, &d.gains, t, order)
        .map_err(|e| ("gains", e.to_string()))?;
    if let Some(integral) = &d.integral {
        c.set_integral(integral)
            .map_err(|e| ("integral", e.to_string()))?;
    }
    Ok(c)
}

/// The stability report of a LABC controller's design on its own model.
pub(super) fn design_stability(
    spec: &ControllerSpec,
    period: f64,
    path: &Path,
    nominal: &labc_codegen::stability::Nominal,
    on_flow: bool,
) -> DesignReport {
    let (l, _) = spec.labc().ok_or("not a LABC controller")?;
    let d = Design::of(spec, path).map_err(|(key, e)| format!("`{key}`: {e}"))?;
    let settings = labc_codegen::stability::Settings {
        params: d.params,
        gains: d.gains,
        period,
        extrapolation: l.extrapolation.map(ExtrapolationName::order),
        integral: d.integral,
        on_flow,
    };
    labc_codegen::stability::ClosedLoop::new(d.model.derived(), &settings)
        .and_then(|mut cl| cl.report(&d.model.name(), nominal))
        .map_err(|e| e.to_string())
}
