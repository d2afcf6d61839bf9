//! `labc check`: will these gains work? The linearised closed loop of a design on its own model
//! ([`labc_codegen::stability`]), its spectral radius and slowest modes, and a map of the
//! spectral radius over two gains.

use crate::figures::FigureError;
use crate::interpreted::{ModelError, SourceModel};
use crate::scenario::WriteError;
use labc_codegen::interpret::IntegralSettings;
use labc_codegen::stability::{ClosedLoop, Nominal, Settings, StabilityError, StabilityReport};
use labc_core::Extrapolation;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What `labc check` was asked (its command-line arguments).
#[derive(Clone, Debug, clap::Args)]
pub struct CheckOptions {
    /// A Rust source file containing `labc_model! { … }` items.
    pub file: PathBuf,
    /// The model (needed when the file declares several).
    #[arg(long)]
    pub model: Option<String>,
    /// The gains: `0.8` (all), `x=0.8,theta=0.5` (by state; an unnamed one takes its group's
    /// value), `tracked=0.8,sacrificed=0.5`. Default 0.5 (1 in continuous time).
    #[arg(long, allow_hyphen_values = true)]
    pub gains: Option<String>,
    /// The model's parameters, `a1=0.24,a2=0.2,…` (every one).
    #[arg(long)]
    pub params: Option<String>,
    /// Integral action, for a design that has it: `K[,window=W][,limit=L]` (`K` for every
    /// integrator; window and limit default to none).
    #[arg(long)]
    pub integral: Option<String>,
    /// The sampling period (s).
    #[arg(long, default_value_t = 0.1)]
    pub period: f64,
    /// zero, first, second or quadratic (the design's default when absent).
    #[arg(long)]
    pub extrapolation: Option<String>,
    /// The speed along the nominal line (in the first two tracked states).
    #[arg(long, default_value_t = 0.3, allow_hyphen_values = true)]
    pub speed: f64,
    /// The nominal line's heading (rad).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub heading: f64,
    /// Linearise about a circle of this radius (at `--speed`, adjusted to a whole number of
    /// samples a lap) instead of a line.
    #[arg(long)]
    pub radius: Option<f64>,
    /// Close the loop on the model's flow (RK4, the command held) even for an Euler design,
    /// whose own model is otherwise its Euler map.
    #[arg(long)]
    pub flow: bool,
    /// Also write a map of ρ over two gains (rho.csv, rho.svg, rho.png).
    #[arg(long)]
    pub map: bool,
    /// The map's axes: two gains or groups (default `tracked,sacrificed`).
    #[arg(long)]
    pub map_gains: Option<String>,
    /// Cells per axis of the map.
    #[arg(long, default_value_t = 50)]
    pub grid: usize,
    /// The map's gain range `lo:hi` (default 0:0.98; 0.1:10 in continuous time).
    #[arg(long)]
    pub range: Option<String>,
    /// The map's folder (default `target/check/<model>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also the other cascade design of the same declaration, at the same gains: the
    /// predictive (lead-shifted) one for a per-step design, the per-step one for a predictive
    /// design (Euler designs); both spectral radii side by side.
    #[arg(long)]
    pub cascades: bool,
}

/// What a check found.
#[derive(Debug)]
pub struct CheckResult {
    /// The report.
    pub report: StabilityReport,
    /// The gains used, by name.
    pub gains: Vec<(String, f64)>,
    /// Where the map went, when asked.
    pub map: Option<PathBuf>,
    /// With `--cascades`: the report of the declared design and of the other cascade design,
    /// each with its name (`per-step`, `predictive`), the declared one first.
    pub cascades: Option<[(String, Result<StabilityReport, String>); 2]>,
    /// Where the design's first step fails from rest with these parameters
    /// ([`labc_codegen::rest::rest_warnings`]).
    pub warnings: Vec<String>,
}

impl CheckResult {
    /// The text `labc check` prints.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let g: Vec<String> = self.gains.iter().map(|(n, k)| format!("{n} {k}")).collect();
        let _ = writeln!(s, "gains: {}", g.join(", "));
        s.push_str(&self.report.to_string());
        if let Some(m) = &self.map {
            let _ = writeln!(s, "map of ρ: {}", m.display());
        }
        for w in &self.warnings {
            let _ = writeln!(s, "warning: {w}");
        }
        if let Some(both) = &self.cascades {
            let _ = writeln!(s, "cascade designs at these gains:");
            for (i, (name, r)) in both.iter().enumerate() {
                let declared = if i == 0 { "  (declared)" } else { "" };
                let _ = match r {
                    Ok(r) => writeln!(
                        s,
                        "  {name:<11} ρ = {:.6}  {}{declared}",
                        r.spectral_radius,
                        r.verdict().name(),
                    ),
                    Err(e) => writeln!(s, "  {name:<11} not analysed: {e}{declared}"),
                };
            }
        }
        s
    }
}

/// The gains from a `--gains` string, in `names` order: a bare number sets every gain not
/// named; `name=value` sets one gain (a state's name) or a group (`tracked`, `sacrificed`). A
/// gain neither named nor covered by a bare number or its group takes the value named for
/// another gain of its group when there is exactly one (`x=0.8,theta=0.5` on a unicycle gives
/// `y` 0.8); else it is an error. Without a string every gain is `default`.
///
/// # Errors
/// A bad number, an unknown name, or a gain left without a value, by name.
pub fn parse_gains(
    spec: Option<&str>,
    names: &[String],
    tracked: &[String],
    default: f64,
) -> Result<Vec<f64>, SpecError> {
    let Some(spec) = spec else {
        return Ok(vec![default; names.len()]);
    };
    let number = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| SpecError::NotANumber(v.trim().to_string()))
    };
    let items = spec
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|item| match item.split_once('=') {
            None => Ok((None, number(item)?)),
            Some((n, v)) => Ok((Some(n.trim()), number(v)?)),
        })
        .collect::<Result<Vec<_>, SpecError>>()?;
    resolve_gains(&items, names, tracked)
}

/// The gains in `names` order from `(name, value)` items, by [`parse_gains`]'s rules: a
/// nameless item sets every gain not named, a name is a gain or a group (`tracked`,
/// `sacrificed`).
///
/// # Errors
/// A non-finite value, an unknown name, or a gain left without a value, by name.
pub fn resolve_gains(
    items: &[(Option<&str>, f64)],
    names: &[String],
    tracked: &[String],
) -> Result<Vec<f64>, SpecError> {
    let mut base = None;
    let mut groups: BTreeMap<&str, f64> = BTreeMap::new();
    let mut named: BTreeMap<String, f64> = BTreeMap::new();
    for &(n, v) in items {
        if !v.is_finite() {
            return Err(SpecError::NotANumber(v.to_string()));
        }
        match n {
            None => base = Some(v),
            Some(g @ ("tracked" | "sacrificed")) => {
                groups.insert(g, v);
            }
            Some(n) if names.iter().any(|m| m == n) => {
                named.insert(n.to_string(), v);
            }
            Some(n) => {
                return Err(SpecError::UnknownGain {
                    gain: n.to_string(),
                    gains: names.to_vec(),
                })
            }
        }
    }
    let group_of = |n: &str| {
        if tracked.iter().any(|t| t == n) {
            "tracked"
        } else {
            "sacrificed"
        }
    };
    names
        .iter()
        .map(|n| {
            if let Some(&v) = named.get(n) {
                return Ok(v);
            }
            let g = group_of(n);
            if let Some(&v) = groups.get(g) {
                return Ok(v);
            }
            if let Some(v) = base {
                return Ok(v);
            }
            let mut same: Vec<f64> = named
                .iter()
                .filter(|(m, _)| group_of(m) == g)
                .map(|(_, &v)| v)
                .collect();
            same.dedup();
            match same.as_slice() {
                [v] => Ok(*v),
                _ => Err(SpecError::NoValue {
                    gain: n.clone(),
                    group: g,
                }),
            }
        })
        .collect()
}

/// `K[,window=W][,limit=L]`: `K` for each of `n` integrators, the window and the limit (∞
/// unless given).
///
/// # Errors
/// A bad number or key.
pub fn parse_integral(spec: &str, n: usize) -> Result<IntegralSettings, SpecError> {
    let mut parts = spec.split(',').map(str::trim);
    let num = |v: &str| {
        v.parse::<f64>()
            .ok()
            .filter(|v| !v.is_nan())
            .ok_or_else(|| SpecError::NotANumber(v.to_string()))
    };
    let k = num(parts.next().unwrap_or(""))?;
    let (mut window, mut limit) = (f64::INFINITY, f64::INFINITY);
    for p in parts {
        match p.split_once('=') {
            Some(("window", v)) => window = num(v.trim())?,
            Some(("limit", v)) => limit = num(v.trim())?,
            _ => return Err(SpecError::UnknownKey(p.to_string())),
        }
    }
    Ok(IntegralSettings {
        window,
        limit,
        ..IntegralSettings::new(vec![k; n])
    })
}

/// `a=1,b=2` as a map.
///
/// # Errors
/// A malformed item or a bad number.
pub fn parse_params(spec: Option<&str>) -> Result<BTreeMap<String, f64>, SpecError> {
    let mut out = BTreeMap::new();
    for item in spec
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
    {
        let (n, v) = item
            .split_once('=')
            .ok_or_else(|| SpecError::NotNameValue(item.to_string()))?;
        let v: f64 = v
            .trim()
            .parse()
            .map_err(|_| SpecError::NotANumber(v.trim().to_string()))?;
        out.insert(n.trim().to_string(), v);
    }
    Ok(out)
}

/// Why a `--gains`, `--params` or `--integral` string is refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SpecError {
    /// A value that is not a (finite, for a gain) number, as given.
    NotANumber(String),
    /// A gain that is neither a state's nor a group's name, with the gains there are.
    UnknownGain {
        /// The name given.
        gain: String,
        /// The model's gains.
        gains: Vec<String>,
    },
    /// A gain left without a value.
    NoValue {
        /// The gain.
        gain: String,
        /// Its group, `tracked` or `sacrificed`.
        group: &'static str,
    },
    /// An `--integral` item that is neither `window=…` nor `limit=…`.
    UnknownKey(String),
    /// A `--params` item that is not `name=value`.
    NotNameValue(String),
}

impl std::fmt::Display for SpecError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SpecError::NotANumber(v) => write!(f, "`{v}` is not a number"),
            SpecError::UnknownGain { gain, gains } => write!(
                f,
                "unknown gain `{gain}`; the gains are: {} (or `tracked`, `sacrificed`)",
                gains.join(", ")
            ),
            SpecError::NoValue { gain, group } => write!(
                f,
                "no value for gain `{gain}`: name it, give its group (`{group}=…`) or a bare number for every gain not named"
            ),
            SpecError::UnknownKey(p) => write!(f, "`{p}`: expected window=… or limit=…"),
            SpecError::NotNameValue(item) => {
                write!(f, "`{item}`: parameters are given as name=value")
            }
        }
    }
}

impl std::error::Error for SpecError {}

/// Why `labc check` has no result.
#[derive(Clone, Debug, PartialEq)]
pub enum CheckError {
    /// The model file cannot be read, does not derive, or its model has no design.
    Model(ModelError),
    /// An option's value is refused: the option (`--gains`, `--params`, …) and why.
    Option {
        /// The option.
        option: &'static str,
        /// Why its value is refused.
        message: String,
    },
    /// The closed loop cannot be analysed, with the design's warnings about its first steps
    /// (which often say why).
    Stability {
        /// The analysis's error.
        error: StabilityError,
        /// The warnings.
        warnings: Vec<String>,
    },
    /// The map's table could not be written.
    Write(WriteError),
    /// The map's figure could not be drawn or written.
    Figure(FigureError),
}

impl CheckError {
    fn option(option: &'static str, message: impl Into<String>) -> Self {
        CheckError::Option {
            option,
            message: message.into(),
        }
    }
}

impl std::fmt::Display for CheckError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CheckError::Model(e) => e.fmt(f),
            CheckError::Option { option, message } => write!(f, "{option}: {message}"),
            CheckError::Stability { error, warnings } => {
                error.fmt(f)?;
                warnings
                    .iter()
                    .try_for_each(|w| write!(f, "\nwarning: {w}"))
            }
            CheckError::Write(e) => e.fmt(f),
            CheckError::Figure(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for CheckError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            CheckError::Model(e) => Some(e),
            CheckError::Stability { error, .. } => Some(error),
            CheckError::Write(e) => Some(e),
            CheckError::Figure(e) => Some(e),
            CheckError::Option { .. } => None,
        }
    }
}

/// Runs `labc check`.
///
/// # Errors
/// [`CheckError`]: the file or the model, a bad option or value, no steady motion along the
/// line, or an I/O error writing the map.
pub fn check(o: &CheckOptions) -> Result<CheckResult, CheckError> {
    let m = SourceModel::load(&o.file, o.model.as_deref()).map_err(CheckError::Model)?;
    check_model(&m, o)
}

/// [`check`] of a model already read (`o.file` and `o.model` are not read again; the map's
/// default folder is still named after the model).
///
/// # Errors
/// As [`check`], but for reading the file.
pub fn check_model(m: &SourceModel, o: &CheckOptions) -> Result<CheckResult, CheckError> {
    let names = m.gain_names().map_err(CheckError::Model)?;
    let code = m.code().expect("gain_names checked the design");
    let tracked: Vec<String> = code.tracked_names().iter().map(|s| s.to_string()).collect();
    let default = if code.program().continuous() {
        1.0
    } else {
        0.5
    };
    let gains = parse_gains(o.gains.as_deref(), &names, &tracked, default)
        .map_err(|e| CheckError::option("--gains", e.to_string()))?;
    let params = m
        .params_by_name(
            &parse_params(o.params.as_deref())
                .map_err(|e| CheckError::option("--params", e.to_string()))?,
        )
        .map_err(|e| CheckError::option("--params", e.to_string()))?;
    let extrapolation = match &o.extrapolation {
        None => None,
        Some(e) => Some(Extrapolation::from_name(e).ok_or_else(|| {
            CheckError::option(
                "--extrapolation",
                format!("`{e}` is not zero, first, second or quadratic"),
            )
        })?),
    };
    // Integral settings for a design without integral action are refused by `check_settings`.
    let integral = match &o.integral {
        None => None,
        Some(spec) => Some(
            parse_integral(spec, code.program().integrators.len())
                .map_err(|e| CheckError::option("--integral", e.to_string()))?,
        ),
    };
    let settings = Settings {
        params,
        gains,
        period: o.period,
        extrapolation,
        integral,
        on_flow: o.flow,
    };
    check_settings(m, o, settings)
}

/// [`check_model`] with the design's settings given as values (the gains in
/// [`SourceModel::gain_names`] order): `o`'s gains, parameters, period, extrapolation, integral
/// action and `flow` are not read; its nominal motion, map and cascades are.
///
/// # Errors
/// As [`check_model`]; integral settings for a design without integral action.
pub fn check_settings(
    m: &SourceModel,
    o: &CheckOptions,
    settings: Settings,
) -> Result<CheckResult, CheckError> {
    let names = m.gain_names().map_err(CheckError::Model)?;
    let code = m.code().expect("gain_names checked the design");
    let program = code.program();
    let continuous = program.continuous();
    let tracked: Vec<String> = code.tracked_names().iter().map(|s| s.to_string()).collect();
    if !(o.speed.is_finite() && o.heading.is_finite()) {
        return Err(CheckError::option(
            "--speed and --heading",
            "both must be finite",
        ));
    }
    if settings.integral.is_some() && program.integrators.is_empty() {
        return Err(CheckError::option(
            "--integral",
            format!("model `{}` declares no integral action", m.name()),
        ));
    }
    let gains = settings.gains.clone();
    let warnings = labc_codegen::rest::rest_warnings(m.derived(), Some(&settings.params));
    let mut cl =
        ClosedLoop::new(m.derived(), &settings).map_err(|error| CheckError::Stability {
            error,
            warnings: warnings.clone(),
        })?;
    let nominal = match o.radius {
        None => Nominal::Line {
            speed: o.speed,
            heading: o.heading,
        },
        Some(radius) => Nominal::Circle {
            radius,
            speed: o.speed,
        },
    };
    let report = cl
        .report(&m.name(), &nominal)
        .map_err(|error| CheckError::Stability {
            error,
            warnings: warnings.clone(),
        })?;
    let cascades = if o.cascades {
        // The other design may be refused (or fail its analysis): the declared one's ρ is
        // still printed, beside the reason.
        let other_report = labc_codegen::with_other_cascade(m.derived())
            .map_err(|e| format!("the design is refused: {e}"))
            .and_then(|other| {
                ClosedLoop::new(&other, &settings)
                    .and_then(|mut other_cl| other_cl.report(&m.name(), &nominal))
                    .map_err(|e| e.to_string())
            });
        let name =
            |predictive: bool| if predictive { "predictive" } else { "per-step" }.to_string();
        let declared = m
            .derived()
            .model
            .design
            .as_ref()
            .is_some_and(|d| d.predictive.is_some());
        Some([
            (name(declared), Ok(report.clone())),
            (name(!declared), other_report),
        ])
    } else {
        None
    };
    let map = if o.map {
        Some(write_map(
            o, m, &mut cl, &nominal, &gains, &names, &tracked, continuous,
        )?)
    } else {
        None
    };
    Ok(CheckResult {
        report,
        gains: names.into_iter().zip(gains).collect(),
        map,
        cascades,
        warnings,
    })
}

/// The indices of the gains an axis name stands for (a gain or a group).
fn axis(name: &str, names: &[String], tracked: &[String]) -> Result<Vec<usize>, CheckError> {
    let pick: Vec<usize> = match name {
        "tracked" => (0..names.len())
            .filter(|&i| tracked.contains(&names[i]))
            .collect(),
        "sacrificed" => (0..names.len())
            .filter(|&i| !tracked.contains(&names[i]))
            .collect(),
        n => names.iter().position(|m| m == n).into_iter().collect(),
    };
    if pick.is_empty() {
        return Err(CheckError::option(
            "--map-gains",
            format!(
                "`{name}` names no gain; the gains are: {} (or `tracked`, `sacrificed`)",
                names.join(", ")
            ),
        ));
    }
    Ok(pick)
}

#[allow(clippy::too_many_arguments)]
fn write_map(
    o: &CheckOptions,
    m: &SourceModel,
    cl: &mut ClosedLoop,
    nominal: &Nominal,
    gains: &[f64],
    names: &[String],
    tracked: &[String],
    continuous: bool,
) -> Result<PathBuf, CheckError> {
    let spec = o.map_gains.as_deref().unwrap_or("tracked,sacrificed");
    let (a, b) = spec.split_once(',').ok_or_else(|| {
        CheckError::option(
            "--map-gains",
            format!("`{spec}`: give two names, e.g. `tracked,sacrificed`"),
        )
    })?;
    let (a, b) = (a.trim(), b.trim());
    let (ia, ib) = (axis(a, names, tracked)?, axis(b, names, tracked)?);
    if ia.iter().any(|i| ib.contains(i)) {
        return Err(CheckError::option(
            "--map-gains",
            format!("`{a}` and `{b}` share a gain"),
        ));
    }
    if o.grid < 2 || o.grid > 1000 {
        return Err(CheckError::option(
            "--grid",
            format!("{}: between 2 and 1000 cells per axis", o.grid),
        ));
    }
    let (lo, hi) = match &o.range {
        None if continuous => (0.1, 10.0),
        None => (0.0, 0.98),
        Some(r) => {
            let (l, h) = r
                .split_once(':')
                .ok_or_else(|| CheckError::option("--range", format!("`{r}`: give lo:hi")))?;
            let p = |v: &str| {
                v.trim().parse::<f64>().map_err(|_| {
                    CheckError::option("--range", format!("`{}` is not a number", v.trim()))
                })
            };
            (p(l)?, p(h)?)
        }
    };
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(CheckError::option(
            "--range",
            format!("{lo}:{hi}: need lo < hi"),
        ));
    }
    let values: Vec<f64> = (0..o.grid)
        .map(|i| lo + (hi - lo) * i as f64 / (o.grid - 1) as f64)
        .collect();
    let grid = cl
        .gain_map(nominal, gains, (&ia, &ib), &values, &values)
        .map_err(|error| CheckError::Stability {
            error,
            warnings: Vec::new(),
        })?;
    let dir = o
        .out
        .clone()
        .unwrap_or_else(|| Path::new("target/check").join(m.name()));
    std::fs::create_dir_all(&dir)
        .map_err(|e| CheckError::Write(WriteError::new(&dir, e.to_string())))?;
    let mut csv = format!("{a},{b},rho\n");
    for (j, row) in grid.iter().enumerate() {
        for (i, c) in row.iter().enumerate() {
            let _ = writeln!(
                csv,
                "{:?},{:?},{}",
                values[i],
                values[j],
                c.map_or(String::new(), |c| format!("{c:?}"))
            );
        }
    }
    let table = dir.join("rho.csv");
    crate::scenario::write_file(&table, csv.as_bytes()).map_err(CheckError::Write)?;
    crate::figures::rho_map(
        &dir.join("rho"),
        &format!(
            "{}: spectral radius of the linearised loop ({} at {:.3} m/s)",
            m.name(),
            match nominal {
                Nominal::Line { .. } => "line",
                Nominal::Circle { .. } => "circle",
            },
            nominal.speed(o.period)
        ),
        (&format!("{a} gain"), &format!("{b} gain")),
        &values,
        &values,
        &grid,
    )
    .map_err(CheckError::Figure)?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn gains_strings() {
        let names = s(&["x", "y", "theta"]);
        let tracked = s(&["x", "y"]);
        let g = |spec| parse_gains(Some(spec), &names, &tracked, 0.5);
        assert_eq!(g("0.8").unwrap(), [0.8, 0.8, 0.8]);
        assert_eq!(g("x=0.8,theta=0.5").unwrap(), [0.8, 0.8, 0.5]);
        assert_eq!(g("tracked=0.7, sacrificed=0.2").unwrap(), [0.7, 0.7, 0.2]);
        assert_eq!(g("0.9,theta=0.3").unwrap(), [0.9, 0.9, 0.3]);
        assert_eq!(
            g("x=0.8,y=0.7").unwrap_err(),
            SpecError::NoValue {
                gain: "theta".into(),
                group: "sacrificed"
            }
        );
        let e = g("q=0.1").unwrap_err();
        assert!(
            matches!(&e, SpecError::UnknownGain { gain, gains } if gain == "q" && gains == &names)
        );
        assert!(e.to_string().contains("unknown gain `q`"));
        assert_eq!(g("x=abc").unwrap_err(), SpecError::NotANumber("abc".into()));
        assert_eq!(g("x=inf").unwrap_err(), SpecError::NotANumber("inf".into()));
        assert_eq!(parse_gains(None, &names, &tracked, 0.5).unwrap(), [0.5; 3]);
        assert_eq!(
            parse_params(Some("a=1,b")).unwrap_err(),
            SpecError::NotNameValue("b".into())
        );
        assert_eq!(parse_params(Some("a=1, b=2")).unwrap().len(), 2);
        assert_eq!(
            parse_integral("0.1,window=5,hold=2", 2).unwrap_err(),
            SpecError::UnknownKey("hold=2".into())
        );
        let i = parse_integral("0.1, limit=3", 2).unwrap();
        assert_eq!((i.window, i.limit), (f64::INFINITY, 3.0));
    }
}
