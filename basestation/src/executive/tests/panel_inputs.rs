//! What the astronaut's web panel relies on: an astronaut who left the plan can
//! rejoin it, and the snapshot carries each agent's reported heading.

use super::*;

#[test]
fn an_astronaut_who_left_and_rejoins_is_planned_in_again() {
    let (mut e, _) = running(vec![
        goto("astronaut0", [5.0, 0.0], 0.0, 5.0),
        goto("rover1", [10.0, 5.0], 0.0, 5.0),
    ]);
    let left = msg(
        &mut e,
        1.0,
        "astronaut0",
        update([1.0, 0.0], help(None, true)),
    );
    let r = plan_request(&left).expect("leaving re-plans");
    e.handle(
        1.2,
        Input::Planned {
            generation: r.generation,
            result: Ok(plan(vec![goto("rover1", [10.0, 5.0], 0.0, 4.0)])),
        },
    );
    let back = msg(
        &mut e,
        2.0,
        "astronaut0",
        update([1.0, 0.0], help(None, false)),
    );
    assert!(back.iter().any(|x| matches!(
        x,
        Effect::Event(TimedEvent { event: ExecEvent::AstronautRejoined { astronaut }, .. })
            if astronaut == "astronaut0"
    )));
    let r = plan_request(&back).expect("rejoining re-plans");
    assert_eq!(r.reason, ReplanReason::AstronautRejoined);
    assert!(
        !r.scenario
            .state
            .disabled
            .contains(&"astronaut0".to_string())
    );
    assert!(!e.snapshot().agents[0].left);
    // Staying in the plan says nothing new.
    let again = msg(
        &mut e,
        2.1,
        "astronaut0",
        update([1.0, 0.0], help(None, false)),
    );
    assert!(plan_request(&again).is_none());
}

#[test]
fn the_snapshot_carries_the_reported_heading() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 5.0], 0.0, 5.0)]);
    msg(
        &mut e,
        0.5,
        "rover1",
        ToExecutive::Update(Update {
            x: 10.0,
            y: 1.0,
            heading: 1.25,
            speed: 1.0,
            energy: 99.0,
            astronaut: None,
        }),
    );
    let view = &e.snapshot().agents[1];
    assert_eq!(view.id, "rover1");
    assert!((view.heading - 1.25).abs() < 1e-6);
}
