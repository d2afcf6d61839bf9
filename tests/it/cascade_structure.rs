//! The timing structure of cascades (`labc_codegen::cascade`): the controllability index of each
//! decided state, each block's lead, the tracked block's `λ₁`, the memory of past decisions a
//! lead-shifted design needs, and when the command reaches internal states, for plants of every
//! depth.

use labc::codegen::cascade::{structure, Prediction};
use labc::codegen::derive_source;

fn of(decl: &str) -> labc::codegen::cascade::Structure {
    let d = derive_source(&format!("labc::labc_model! {{ {decl} }}"), None).unwrap();
    structure(&d.model, &d.controller.unwrap().plan)
}

#[test]
fn leads_of_cascades_of_every_depth() {
    // Inputs in the tracked rows: no lead (the per-step design is already exact).
    let point = of(
        "pub struct PointAhead; params { a } states { px, py, theta } inputs { v, w }
        dynamics { der(px) = v * cos(theta) - a * w * sin(theta);
                   der(py) = v * sin(theta) + a * w * cos(theta); der(theta) = w; }
        tracked { px, py } sacrificed { theta }",
    );
    assert_eq!(point.lambda1, 0);
    assert!(point.memory.is_empty());
    assert_eq!(point.internal_reach, [(2, Some(1))]);
    // The kinematic unicycle: one level of sacrificed heading.
    let uni = of(
        "pub struct Uni; params { } states { x, y, theta } inputs { v, w }
        dynamics { der(x) = v * cos(theta); der(y) = v * sin(theta); der(theta) = w; }
        tracked { x, y } sacrificed { theta }",
    );
    assert_eq!(uni.lambda1, 1);
    assert_eq!(uni.index, [None, None, Some(1)]);
    assert_eq!(uni.leads, [vec![1], vec![0]]);
    // A lag on both velocities: λ₁ = 2, and the memory of the worked example: v_ez at n and
    // n+1, theta_ez at n+1, w_ez at n.
    let lag = of(
        "pub struct Lag; params { tau } states { x, y, theta, v, w } inputs { vc, wc }
        dynamics { der(x) = v * cos(theta); der(y) = v * sin(theta); der(theta) = w;
                   der(v) = (vc - v) / tau; der(w) = (wc - w) / tau; }
        tracked { x, y } sacrificed { theta, v, w }",
    );
    assert_eq!(lag.lambda1, 2);
    assert_eq!(lag.index, [None, None, Some(2), Some(1), Some(1)]);
    let mut mem = lag.memory.clone();
    mem.sort();
    assert_eq!(mem, [(2, 1), (3, 2), (4, 1)]);
    // Its predictions: x, y at n+2 rolled out with the emitted speed law (planned); the heading
    // at n+1 fixed by the measured turn rate.
    use Prediction::{Fixed, Planned};
    assert_eq!(lag.predictions[0][0], [(0, Planned), (1, Planned)]);
    assert_eq!(lag.predictions[1], [vec![(2, Fixed)], vec![]]);
    // A drag-free hovercraft thrusting along its heading: λ₁ = 3.
    let hover = of(
        "pub struct Hover; params { } states { x, y, vx, vy, theta, w }
        inputs { thrust, torque }
        dynamics { der(x) = vx; der(y) = vy; der(vx) = thrust * cos(theta);
                   der(vy) = thrust * sin(theta); der(theta) = w; der(w) = torque; }
        tracked { x, y } sacrificed { vx, vy, theta, w }",
    );
    assert_eq!(hover.lambda1, 3);
    assert_eq!(hover.index[4], Some(2));
    assert_eq!(hover.index[2], Some(3));
    let text = hover.to_string();
    assert!(
        text.contains("λ₁ = 3") && text.contains("r_n … r_n+4"),
        "{text}"
    );
}

#[test]
fn the_vessels_sway_is_reached_two_samples_ahead() {
    let src = std::fs::read_to_string("labc-models/src/vessel.rs").unwrap();
    let d = derive_source(&src, Some("Vessel")).unwrap();
    let s = structure(&d.model, &d.controller.unwrap().plan);
    assert_eq!(s.lambda1, 2);
    assert_eq!(s.internal_reach, [(4, Some(2))]);
    // The sway two samples ahead depends on this step's decisions, which no decision places.
    assert!(s.predictions[0][0].contains(&(4, Prediction::Circular)));
}

#[test]
fn cascade_per_step_is_the_default_design() {
    let decl = |extra: &str| {
        format!(
            "labc::labc_model! {{ pub struct Uni; params {{ }} states {{ x, y, theta }} inputs {{ v, w }}
             dynamics {{ der(x) = v * cos(theta); der(y) = v * sin(theta); der(theta) = w; }}
             tracked {{ x, y }} sacrificed {{ theta }} {extra} }}"
        )
    };
    let a = derive_source(&decl(""), None).unwrap();
    let b = derive_source(&decl("cascade = per_step;"), None).unwrap();
    let stmts =
        |d: &labc::codegen::Derived| format!("{:?}", d.controller.as_ref().unwrap().program.stmts);
    assert_eq!(stmts(&a), stmts(&b));
    // The predictive design of the same plant is another program: it reads z_ref,n+2 and keeps
    // its past decision of the heading.
    let c = derive_source(&decl("cascade = predictive;"), None).unwrap();
    let p = &c.controller.as_ref().unwrap().program;
    assert_eq!((p.lead, p.preview(), p.fifo.len()), (Some(1), 2, 1));
    assert_ne!(stmts(&a), stmts(&c));
}
