//! An agent that stops moving part-way through a traverse: its delay stays finite and
//! grows, every message to the team stays finite, and the team is re-planned around it.

use protocol::FiniteValues;

use super::*;

/// Every message the effects send is finite (a text-framed agent is disconnected by
/// the first one that is not).
fn assert_finite_sends(effects: &[Effect], t: f64) {
    for f in effects {
        if let Effect::Send { agent, message } = f {
            assert!(message.is_finite(), "at {t} s to {agent}: {message:?}");
        }
    }
}

#[test]
fn an_astronaut_that_stops_walking_gets_a_finite_growing_delay_and_is_planned_around() {
    // astronaut0 is to walk 20 m to (0, 20); it says Hello and never moves.
    let (mut e, first) = running(vec![
        goto("astronaut0", [0.0, 20.0], 0.0, 20.0),
        goto("rover1", [10.0, 5.0], 0.0, 5.0),
    ]);
    assert_finite_sends(&first, 0.1);
    let mut delays = Vec::new();
    let mut around_at = None;
    for k in 1..=900 {
        let t = 0.1 + f64::from(k) * 0.1;
        let mut effects = msg(&mut e, t, "astronaut0", update([0.0, 0.0], None));
        effects.extend(msg(&mut e, t, "rover1", update([10.0, 1.0], None)));
        effects.extend(msg(&mut e, t, "rover2", update([30.0, 0.0], None)));
        effects.extend(e.handle(t, Input::Tick));
        assert_finite_sends(&effects, t);
        for ev in events(&effects) {
            if let ExecEvent::Late { agent, delay_s, .. } = ev
                && agent == "astronaut0"
            {
                assert!(delay_s.is_finite(), "delay {delay_s} at {t} s");
                delays.push(*delay_s);
            }
        }
        let delay = e.snapshot().agents[0].delay_s;
        assert!(delay.is_finite(), "stored delay {delay} at {t} s");
        if let Some(r) = plan_request(&effects) {
            // The planner would give a walking astronaut its walk again.
            let planned_around = r.scenario.state.disabled.contains(&"astronaut0".into());
            if planned_around && around_at.is_none() {
                around_at = Some(t);
            }
            let actions = if planned_around {
                vec![]
            } else {
                vec![goto("astronaut0", [0.0, 20.0], 0.0, 20.0)]
            };
            let applied = e.handle(
                t,
                Input::Planned {
                    generation: r.generation,
                    result: Ok(plan(actions)),
                },
            );
            assert_finite_sends(&applied, t);
        }
    }
    assert!(
        delays.windows(2).all(|w| w[1] > w[0]),
        "the delay grows while it stands: {delays:?}"
    );
    let Some(at) = around_at else {
        panic!("the stalled astronaut is never planned around: {delays:?}")
    };
    // The window (3 s) fills, then the delay passes the 30 s re-plan threshold.
    assert!(at > 20.0 && at < 60.0, "planned around at {at} s");
    assert!(e.snapshot().agents[0].current.is_none(), "its walk is over");
}

#[test]
fn a_stalled_agent_that_moves_again_is_planned_back_in() {
    let (mut e, _) = running(vec![
        goto("astronaut0", [0.0, 20.0], 0.0, 20.0),
        goto("rover1", [10.0, 100.0], 0.0, 100.0),
    ]);
    let mut around = false;
    let mut t = 0.1;
    while !around && t < 90.0 {
        t += 0.1;
        let mut effects = msg(&mut e, t, "astronaut0", update([0.0, 0.0], None));
        // rover1 keeps to its plan, so the mission is not over.
        effects.extend(msg(&mut e, t, "rover1", update([10.0, t], None)));
        effects.extend(msg(&mut e, t, "rover2", update([30.0, 0.0], None)));
        effects.extend(e.handle(t, Input::Tick));
        if let Some(r) = plan_request(&effects) {
            around = r.scenario.state.disabled.contains(&"astronaut0".into());
            e.handle(
                t,
                Input::Planned {
                    generation: r.generation,
                    result: Ok(plan(vec![goto("rover1", [10.0, 100.0], 0.0, 100.0 - t)])),
                },
            );
        }
    }
    assert!(around, "planned around by {t} s");
    let view = &e.snapshot().agents[0];
    assert!(
        view.current.is_none() && view.queue.is_empty(),
        "no work for it"
    );
    // A step within the arrival tolerance is no move.
    let still = msg(&mut e, t + 0.5, "astronaut0", update([0.0, 0.4], None));
    assert!(plan_request(&still).is_none());
    // It walks off by itself: it can work again.
    let moved = msg(&mut e, t + 1.0, "astronaut0", update([0.0, 5.0], None));
    assert!(
        events(&moved)
            .iter()
            .any(|ev| matches!(ev, ExecEvent::MovingAgain { agent } if agent == "astronaut0"))
    );
    let r = plan_request(&moved).expect("a re-plan with the astronaut");
    assert!(
        r.scenario.state.disabled.is_empty(),
        "{:?}",
        r.scenario.state
    );
}
