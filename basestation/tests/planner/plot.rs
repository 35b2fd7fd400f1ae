//! The plan's picture stays drawable whatever the numbers it is given: positions and
//! times near the limit of a float (which scenario bounds now refuse at load) still
//! give an SVG, in bounded time, rather than a tick loop that never ends.

use std::sync::mpsc;
use std::time::Duration;

use basestation::planner::builtin;
use basestation::planner::model::Model;
use basestation::planner::plot;
use basestation::{Action, Plan};

fn plan(actions: Vec<Action>, makespan_s: f64) -> Plan {
    Plan {
        scenario: "huge".into(),
        tasks_done: 1,
        value: 1.0,
        makespan_s,
        rescue_arrival_s: None,
        elapsed_ms: 1.0,
        expansions: 1,
        partial_plans: 1,
        exhausted: false,
        unassigned: Vec::new(),
        actions,
    }
}

#[test]
fn a_plan_with_positions_and_times_near_the_float_limit_is_drawn_in_bounded_time() {
    let mut s = builtin::scenario("thesis-base").unwrap();
    s.agents[0].position = [1e308, -1e308];
    s.agents[1].position = [-1e308, 1e308];
    s.agents[2].energy = 1e308;
    s.tasks[0].position = [1e308, 1e308];
    let model = Model::new(&s).unwrap();
    let rover = s.agents[1].id.clone();
    let task = s.tasks[0].id.clone();
    let cases = [
        plan(
            vec![
                Action::Goto {
                    agents: vec![rover.clone()],
                    to: [1e308, 1e308],
                    start_s: 0.0,
                    end_s: 1e308,
                },
                Action::Execute {
                    agents: vec![rover],
                    task,
                    start_s: 1e308,
                    end_s: f64::INFINITY,
                },
            ],
            f64::INFINITY,
        ),
        // Everything at one point, at one instant: a zero-width range.
        plan(Vec::new(), 0.0),
    ];
    let dir = std::env::temp_dir().join(format!("basestation-huge-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (n, p) in cases.into_iter().enumerate() {
        let path = dir.join(format!("plan-{n}.svg"));
        let (tx, rx) = mpsc::channel();
        let (m, out) = (model.clone(), path.clone());
        std::thread::spawn(move || {
            let _ = tx.send(plot::draw(&m, &p, &out).map_err(|e| e.to_string()));
        });
        let drawn = rx
            .recv_timeout(Duration::from_secs(30))
            .unwrap_or_else(|_| panic!("case {n}: the plot did not finish in 30 s"));
        assert_eq!(drawn, Ok(()), "case {n}");
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.len() < 2_000_000,
            "case {n}: {} bytes",
            svg.len()
        );
    }
}
