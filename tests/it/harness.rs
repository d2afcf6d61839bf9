//! The harness: RK4 against an analytic solution, name-matched measurements, saturation,
//! disturbances and the CSV trace.

use labc::core::csv_io::Table;
use labc::core::harness::{
    integrate_period, simulate, Disturbance, DisturbanceShape, DisturbanceTarget, Rk4Scratch,
    SimConfig, SimError,
};
use labc::core::trajectory::Planar;
use labc::models::{
    DynamicPreset, Kanayama, KanayamaGains, PioneerKinematic, PioneerKinematicController,
    PioneerKinematicGains,
};
use labc::{Extrapolation, Model};

/// The unicycle with constant V, W moves on a circular arc:
/// `x = x0 + V/W (sin(θ0 + W t) − sin θ0)`, `y = y0 − V/W (cos(θ0 + W t) − cos θ0)`.
fn arc(s0: [f64; 3], v: f64, w: f64, t: f64) -> [f64; 3] {
    let th = s0[2] + w * t;
    [
        s0[0] + v / w * (th.sin() - s0[2].sin()),
        s0[1] - v / w * (th.cos() - s0[2].cos()),
        th,
    ]
}

#[test]
fn rk4_matches_the_arc_with_fourth_order_convergence() {
    let plant = PioneerKinematic {};
    let s0 = [0.3, -0.2, 0.4];
    let (v, w, t) = (0.8, 1.3, 2.0);
    let exact = arc(s0, v, w, t);
    let err = |substeps: usize| {
        let mut x = s0.to_vec();
        integrate_period(
            &plant,
            &mut x,
            &[v, w],
            t,
            substeps,
            &mut Rk4Scratch::new(3),
        );
        (0..3).map(|i| (x[i] - exact[i]).abs()).fold(0.0, f64::max)
    };
    let (e4, e8, e16) = (err(4), err(8), err(16));
    assert!(e16 < 1e-6, "{e16}");
    for ratio in [e4 / e8, e8 / e16] {
        assert!(
            (13.0..19.0).contains(&ratio),
            "halving h should divide the error by ~16, got {ratio}"
        );
    }
}

#[test]
fn kinematic_controller_reads_pose_from_the_dynamic_plant_and_limits_apply() {
    let plant = DynamicPreset::P3dxLaser.model();
    assert_eq!(plant.state_names(), ["x", "y", "theta", "v", "w"]);
    let mut c = PioneerKinematicController::new(
        PioneerKinematic {},
        PioneerKinematicGains::uniform(0.9),
        0.1,
        Extrapolation::Zero,
    )
    .unwrap();
    let config = SimConfig {
        duration: 20.0,
        substeps: 10,
        limits: vec![Some(0.75), Some(1.745)],
        disturbances: vec![Disturbance {
            target: DisturbanceTarget::Input(0),
            shape: DisturbanceShape::Pulse {
                value: 0.1,
                start: 5.0,
                end: 6.0,
            },
        }],
    };
    let trace = simulate(&plant, &[0.0; 5], &mut c, &Planar::paper_eight(), &config).unwrap();
    assert_eq!(trace.time.len(), 200);
    for n in 0..trace.time.len() {
        assert!(trace.applied[n][0].abs() <= 0.75 && trace.applied[n][1].abs() <= 1.745);
        let t = trace.time[n];
        let d = if (5.0..6.0).contains(&t) { 0.1 } else { 0.0 };
        let expected = (trace.commands[n][0] + d).clamp(-0.75, 0.75);
        assert_eq!(trace.applied[n][0], expected, "at t = {t}");
    }
    // The first command saturates (1.4 m initial error).
    assert!(trace.saturated[0]);
    // The robot ends up close to the reference.
    let last = trace.time.len() - 1;
    let e = (trace.reference[last][0] - trace.states[last][0])
        .hypot(trace.reference[last][1] - trace.states[last][1]);
    assert!(e < 0.05, "final error {e}");
    // The CSV has one column per state, reference and command, named after the models' names.
    let table = trace.to_table();
    assert_eq!(
        table.columns,
        ["t", "x", "y", "theta", "v", "w", "x_ref", "y_ref", "v_cmd", "w_cmd", "vc", "wc"]
    );
    let back = Table::from_csv_str(&table.to_csv_string()).unwrap();
    assert_eq!(back, table);
}

#[test]
fn bad_settings_and_mismatched_plant_and_controller_are_reported() {
    let plant = PioneerKinematic {};
    let eight = Planar::paper_eight();
    let config = |limits: Vec<Option<f64>>| SimConfig {
        duration: 1.0,
        substeps: 1,
        limits,
        disturbances: vec![],
    };
    let mut c = Kanayama::new(KanayamaGains::default(), 0.1).unwrap();
    // One limit for a two-input plant; a non-finite initial state.
    let e = simulate(&plant, &[0.0; 3], &mut c, &eight, &config(vec![None])).unwrap_err();
    assert!(matches!(e, SimError::Config(_)), "{e:?}");
    let e = simulate(
        &plant,
        &[f64::NAN, 0.0, 0.0],
        &mut c,
        &eight,
        &config(vec![None, None]),
    )
    .unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    // A measured state the plant does not have.
    let mut p = Probe {
        states: &["x", "heading"],
        inputs: &["v", "w"],
        seen: vec![],
    };
    let e = simulate(&plant, &[0.0; 3], &mut p, &eight, &config(vec![None, None])).unwrap_err();
    assert!(
        matches!(&e, SimError::MissingMeasurement { name, .. } if name == "heading"),
        "{e:?}"
    );
    assert!(e.to_string().contains("x, y, theta"), "{e}");
    // Three commands for two plant inputs.
    let mut p = Probe {
        states: &["x"],
        inputs: &["v", "w", "z"],
        seen: vec![],
    };
    let e = simulate(&plant, &[0.0; 3], &mut p, &eight, &config(vec![None, None])).unwrap_err();
    assert_eq!(
        e,
        SimError::InputCount {
            controller: 3,
            plant: 2
        }
    );
    // A one-component reference for two tracked states.
    let line = labc::core::trajectory::Sampled::new(
        vec!["x".into()],
        vec![0.0, 1.0],
        vec![vec![0.0, 1.0]],
    )
    .unwrap();
    let mut p = Probe {
        states: &["x"],
        inputs: &["v", "w"],
        seen: vec![],
    };
    let e = simulate(&plant, &[0.0; 3], &mut p, &line, &config(vec![None, None])).unwrap_err();
    assert_eq!(
        e,
        SimError::ReferenceDim {
            tracked: 2,
            reference: 1
        }
    );
}

/// Records what the harness hands over.
struct Probe {
    states: &'static [&'static str],
    inputs: &'static [&'static str],
    seen: Vec<(Vec<f64>, Vec<Option<f64>>)>,
}

impl labc::Controller for Probe {
    fn state_names(&self) -> &'static [&'static str] {
        self.states
    }
    fn input_names(&self) -> &'static [&'static str] {
        self.inputs
    }
    fn tracked_names(&self) -> &'static [&'static str] {
        &["x", "y"]
    }
    fn period(&self) -> f64 {
        0.1
    }
    fn reset(&mut self) {}
    fn step(
        &mut self,
        input: &labc::core::StepInput<'_>,
        command: &mut [f64],
    ) -> Result<(), labc::ControlError> {
        self.seen
            .push((input.state.to_vec(), input.measured_inputs.to_vec()));
        command.copy_from_slice(&[0.3, 0.2]);
        Ok(())
    }
}

#[test]
fn measurements_are_matched_by_name_and_inputs_measured_when_the_plant_has_them() {
    let config = SimConfig {
        duration: 0.5,
        substeps: 4,
        limits: vec![None, None],
        disturbances: vec![],
    };
    let dynamic = DynamicPreset::P3dx.model();
    let mut p = Probe {
        states: &["theta", "x"],
        inputs: &["v", "w"],
        seen: vec![],
    };
    let trace = simulate(
        &dynamic,
        &[1.0, 2.0, 0.5, 0.0, 0.0],
        &mut p,
        &Planar::paper_eight(),
        &config,
    )
    .unwrap();
    for (n, (state, inputs)) in p.seen.iter().enumerate() {
        let x = &trace.states[n];
        assert_eq!(
            state,
            &vec![x[2], x[0]],
            "theta, x in the controller's order"
        );
        assert_eq!(
            inputs,
            &vec![Some(x[3]), Some(x[4])],
            "the robot's v, w as measured inputs"
        );
    }
    assert!(
        p.seen[4].1[0].unwrap() > 0.0,
        "the speed loop responds to the command"
    );
    let kinematic = PioneerKinematic {};
    let mut p = Probe {
        states: &["theta", "x"],
        inputs: &["v", "w"],
        seen: vec![],
    };
    simulate(
        &kinematic,
        &[0.0; 3],
        &mut p,
        &Planar::paper_eight(),
        &config,
    )
    .unwrap();
    assert!(
        p.seen.iter().all(|(_, m)| m == &vec![None, None]),
        "the kinematic plant has no v, w states"
    );
    // Each input is matched on its own.
    let mut p = Probe {
        states: &["theta", "x"],
        inputs: &["turn", "v"],
        seen: vec![],
    };
    let trace = simulate(
        &dynamic,
        &[0.0, 0.0, 0.0, 0.2, 0.0],
        &mut p,
        &Planar::paper_eight(),
        &config,
    )
    .unwrap();
    assert!(p
        .seen
        .iter()
        .enumerate()
        .all(|(n, (_, m))| m == &vec![None, Some(trace.states[n][3])]));
}

labc::labc_model! {
    /// `ẋ = u`, `ẏ = 0`: a plant whose state disturbances have closed-form effects.
    pub struct Drifting;
    params { }
    states { x, y }
    inputs { u }
    dynamics {
        der(x) = u;
        der(y) = 0.0 * u;
    }
}

/// Always commands zero.
struct Idle;

impl labc::Controller for Idle {
    fn state_names(&self) -> &'static [&'static str] {
        &["x"]
    }
    fn input_names(&self) -> &'static [&'static str] {
        &["u"]
    }
    fn tracked_names(&self) -> &'static [&'static str] {
        &["x"]
    }
    fn period(&self) -> f64 {
        0.1
    }
    fn reset(&mut self) {}
    fn step(
        &mut self,
        _: &labc::StepInput<'_>,
        command: &mut [f64],
    ) -> Result<(), labc::ControlError> {
        command[0] = 0.0;
        Ok(())
    }
}

#[test]
fn state_disturbances_act_on_the_derivatives() {
    // A pulse of 2 on ẋ for 1 s moves x by exactly 2; a sine on ẏ integrates to
    // (1 − cos ωt)/ω, up to the hold over each 0.01 s substep.
    let config = SimConfig {
        duration: 3.0,
        substeps: 10,
        limits: vec![None],
        disturbances: vec![
            Disturbance {
                target: DisturbanceTarget::State(0),
                shape: DisturbanceShape::Pulse {
                    value: 2.0,
                    start: 0.0,
                    end: 1.0,
                },
            },
            Disturbance {
                target: DisturbanceTarget::State(1),
                shape: DisturbanceShape::Sine {
                    amplitude: 1.0,
                    omega: 2.0,
                    phase: 0.0,
                    start: 0.0,
                    end: f64::INFINITY,
                },
            },
        ],
    };
    let reference = Planar::Line {
        start: [0.0, 0.0],
        velocity: [0.0, 0.0],
    };
    let trace = simulate(
        &Drifting {},
        &[0.0, 0.0],
        &mut Idle,
        &OneAxis(reference.clone()),
        &config,
    )
    .unwrap();
    let last = trace.states.last().unwrap();
    // The last recorded state is at t = 2.9 s.
    assert!((last[0] - 2.0).abs() < 1e-12, "{last:?}");
    let t: f64 = 2.9;
    let want = (1.0 - (2.0 * t).cos()) / 2.0;
    assert!((last[1] - want).abs() < 0.02, "{} vs {want}", last[1]);
    // A state out of range is a configuration error.
    let mut bad = config.clone();
    bad.disturbances[0].target = DisturbanceTarget::State(7);
    assert!(matches!(
        simulate(
            &Drifting {},
            &[0.0, 0.0],
            &mut Idle,
            &OneAxis(reference),
            &bad
        ),
        Err(SimError::Config(_))
    ));
}

/// The x component of a planar reference.
struct OneAxis(Planar);

impl labc::core::trajectory::Trajectory for OneAxis {
    fn dim(&self) -> usize {
        1
    }
    fn sample(&self, t: f64, pos: &mut [f64], vel: &mut [f64], acc: &mut [f64]) {
        let (mut p, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        self.0.sample(t, &mut p, &mut v, &mut a);
        pos[0] = p[0];
        vel[0] = v[0];
        acc[0] = a[0];
    }
}

#[test]
fn trace_columns_stay_distinct_when_a_plain_name_looks_derived() {
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<String>>();
    let trace = labc::core::harness::Trace {
        state_names: names(&["x", "x_ref"]),
        tracked_names: names(&["x"]),
        command_names: names(&["speed"]),
        plant_input_names: names(&["speed", "speed_cmd"]),
        time: vec![0.0],
        states: vec![vec![1.0, 2.0]],
        reference: vec![vec![3.0]],
        tracked_index: vec![0],
        commands: vec![vec![4.0]],
        applied: vec![vec![5.0, 6.0]],
        saturated: vec![false],
        clamped: vec![false],
        limits: vec![None, None],
        step_seconds: vec![0.0],
    };
    let t = trace.to_table();
    assert_eq!(
        t.columns,
        [
            "t",
            "x",
            "x_ref",
            "x__ref",
            "speed__cmd",
            "speed",
            "speed_cmd"
        ]
    );
    assert_eq!(t.rows[0], [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    // Read back, every column is where its name says.
    let back = Table::from_csv_str(&t.to_csv_string()).unwrap();
    assert_eq!(back, t);
}

/// `labc run` streams each controller's samples to its CSV and accumulates its metrics as the
/// run goes (memory independent of the duration): the files and the metrics are those of the
/// run kept in memory, to the bit.
#[test]
fn a_streamed_run_writes_what_the_run_in_memory_holds() {
    let path = std::path::Path::new("scenarios/eight-limits.toml");
    let mut kept = labc::scenario::Scenario::load(path).unwrap();
    let kept = kept.run().unwrap();
    let dir = std::env::temp_dir().join(format!("labc-streamed-{}", std::process::id()));
    let mut streamed = labc::scenario::Scenario::load(path).unwrap();
    let streamed = streamed.run_and_write(&dir).unwrap();
    assert_eq!(kept.len(), streamed.len());
    assert!(kept.len() >= 2);
    let no_clock = |m: &labc::core::metrics::Metrics| {
        let mut m = m.clone();
        m.mean_step_seconds = 0.0;
        m.max_step_seconds = 0.0;
        m
    };
    for (k, s) in kept.iter().zip(&streamed) {
        assert_eq!(k.name, s.name);
        assert!(s.trace.is_empty() && !k.trace.is_empty());
        let mut csv = Vec::new();
        k.trace.write_csv(&mut csv).unwrap();
        let written = std::fs::read(dir.join(format!("{}.csv", k.name))).unwrap();
        assert!(written == csv, "{}: the CSV differs", k.name);
        assert_eq!(no_clock(&k.metrics), no_clock(&s.metrics), "{}", k.name);
        assert_eq!(k.max_violation.to_bits(), s.max_violation.to_bits());
        assert!(s.metrics.max_step_seconds > 0.0);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
