//! The agent over protocol's in-memory transport: a test executive on the other
//! end, a fake body that records what it is told, fake tasks, and time passed in.

use std::collections::{BTreeMap, VecDeque};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use protocol::transport::{MemoryTransport, memory_pair};
use protocol::{Key, Link, Name, Outcome, Signer, ToAgent, ToExecutive, Verifier, name};

use super::body::RoverBody;
use super::energy::EnergyMeter;
use super::link::{Connector, LinkClient, LinkTiming, rover_hello};
use super::mission::{
    GOTO_TASK_TYPE, Mission, MissionRules, NO_TASK, Observation, TaskEntry, TaskStart,
};
use super::runner::Agent;
use super::tasks::{TaskExecutor, TaskResult};
use crate::config::agent::Routine;
use crate::config::{EnergyConfig, TaskKind};
use crate::nav::pose::{Point, Pose};

const LINK_TIMEOUT: Duration = Duration::from_secs(1);

/// Hands each new connection's far end to the test.
struct MemoryConnector {
    ends: Sender<MemoryTransport>,
}

impl Connector for MemoryConnector {
    type Transport = MemoryTransport;

    fn connect(&mut self) -> Result<MemoryTransport, String> {
        let (rover, executive) = memory_pair();
        self.ends.send(executive).map_err(|e| e.to_string())?;
        Ok(rover)
    }

    fn is_connection(&self) -> bool {
        true
    }

    fn describe(&self) -> String {
        "memory".into()
    }
}

#[derive(Debug, Clone, PartialEq)]
enum BodyCommand {
    Drive(Point),
    Hold,
}

#[derive(Default)]
struct BodyState {
    pose: Pose,
    commands: Vec<BodyCommand>,
    fault: Option<String>,
    drive_failure: Option<String>,
}

#[derive(Clone, Default)]
struct FakeBody(Arc<Mutex<BodyState>>);

impl FakeBody {
    fn commands(&self) -> Vec<BodyCommand> {
        self.0.lock().unwrap().commands.clone()
    }
    fn place(&self, x: f64, y: f64) {
        self.0.lock().unwrap().pose = Pose { x, y, heading: 0.0 };
    }
}

impl RoverBody for FakeBody {
    fn observe(&self, now: Duration) -> Observation {
        let state = self.0.lock().unwrap();
        Observation {
            now,
            pose: state.pose,
            speed_mps: 0.0,
            odometer_m: state.pose.x,
            plan_done: false,
            fault: state.fault.clone(),
            drive_failure: state.drive_failure.clone(),
        }
    }
    fn drive_to(&mut self, goal: Point) {
        self.0
            .lock()
            .unwrap()
            .commands
            .push(BodyCommand::Drive(goal));
    }
    fn hold(&mut self) {
        self.0.lock().unwrap().commands.push(BodyCommand::Hold);
    }
}

#[derive(Default)]
struct TaskState {
    started: Vec<TaskStart>,
    cancelled: usize,
    results: VecDeque<TaskResult>,
}

#[derive(Clone, Default)]
struct FakeTasks(Arc<Mutex<TaskState>>);

impl TaskExecutor for FakeTasks {
    fn start(&mut self, task: TaskStart) {
        self.0.lock().unwrap().started.push(task);
    }
    fn cancel(&mut self) {
        self.0.lock().unwrap().cancelled += 1;
    }
    fn poll(&mut self) -> Option<TaskResult> {
        self.0.lock().unwrap().results.pop_front()
    }
}

type ExecutiveEnd = Link<MemoryTransport, ToAgent, ToExecutive>;

struct Rig {
    agent: Agent<MemoryConnector, FakeBody, FakeTasks>,
    body: FakeBody,
    tasks: FakeTasks,
    ends: Receiver<MemoryTransport>,
    executive: Option<ExecutiveEnd>,
    key: Option<Key>,
    now: Duration,
    heard: Vec<ToExecutive>,
}

fn n(s: &str) -> Name {
    name(s).unwrap()
}

fn task_table() -> BTreeMap<String, TaskEntry> {
    let mut tasks = BTreeMap::new();
    let entry = |kind| TaskEntry { kind, energy: 5.0 };
    tasks.insert(
        "TAKE_PICTURE".into(),
        entry(TaskKind::Routine(Routine::TakePicture)),
    );
    tasks.insert(
        "WATER_TEST".into(),
        entry(TaskKind::Simulated { duration_s: 2.0 }),
    );
    tasks.insert(
        "ROCK_SAMPLING".into(),
        entry(TaskKind::Refused("this rover has no arm".into())),
    );
    tasks
}

fn rig_with(key: Option<Key>) -> Rig {
    let (tx, ends) = channel();
    let timing = LinkTiming {
        link_timeout: LINK_TIMEOUT,
        retry: Duration::from_millis(500),
        silent_reconnect: Duration::from_secs(5),
    };
    let link = LinkClient::new(
        MemoryConnector { ends: tx },
        rover_hello(n("rover1"), &[n("TAKING_PICTURE")]),
        protocol::Framing::Binary,
        key.clone(),
        timing,
    );
    let rules = MissionRules {
        link_timeout: LINK_TIMEOUT,
        arrival_tolerance_m: 0.15,
        update_period: Duration::from_millis(100),
    };
    let energy = EnergyMeter::new(&EnergyConfig {
        initial: 100.0,
        per_metre: 1.0,
        per_second: 0.0,
    });
    let mission = Mission::new(rules, task_table(), energy, Duration::ZERO);
    let body = FakeBody::default();
    let tasks = FakeTasks::default();
    let agent = Agent::new(link, mission, body.clone(), tasks.clone(), 100_000.0);
    Rig {
        agent,
        body,
        tasks,
        ends,
        executive: None,
        key,
        now: Duration::ZERO,
        heard: Vec::new(),
    }
}

fn rig() -> Rig {
    let mut rig = rig_with(None);
    rig.run_for(Duration::from_millis(50));
    rig
}

impl Rig {
    /// Steps the agent every 10 ms for `time`, the executive reading what comes.
    fn run_for(&mut self, time: Duration) {
        let end = self.now + time;
        while self.now < end {
            self.now += Duration::from_millis(10);
            self.agent.step(self.now);
            self.take_connection();
            self.listen();
        }
    }

    fn take_connection(&mut self) {
        while let Ok(end) = self.ends.try_recv() {
            let (signer, verifier) = match &self.key {
                Some(k) => (
                    Some(Signer::new(k.clone())),
                    Some(Verifier::new(k.clone(), true)),
                ),
                None => (None, None),
            };
            self.executive = Some(Link::binary(end, n("basestation"), signer, verifier));
        }
    }

    fn listen(&mut self) {
        let Some(exec) = self.executive.as_mut() else {
            return;
        };
        while let Ok(Some(received)) = exec.poll() {
            self.heard.push(received.message);
        }
    }

    /// The executive sends `message` (and the agent steps once to take it).
    fn say(&mut self, message: ToAgent) {
        self.executive
            .as_mut()
            .expect("connected")
            .send(&message)
            .expect("sent");
        self.run_for(Duration::from_millis(10));
    }

    fn heard_since(&self, from: usize) -> &[ToExecutive] {
        &self.heard[from..]
    }

    fn arrivals(&self) -> Vec<(f32, f32)> {
        self.heard
            .iter()
            .filter_map(|m| match m {
                ToExecutive::Arrived { x, y } => Some((*x, *y)),
                _ => None,
            })
            .collect()
    }

    fn completions(&self) -> Vec<(String, u32, Outcome)> {
        self.heard
            .iter()
            .filter_map(|m| match m {
                ToExecutive::TaskCompletion {
                    task_type,
                    task,
                    outcome,
                } => Some((task_type.to_string(), *task, outcome.clone())),
                _ => None,
            })
            .collect()
    }
}

fn failure_reason(outcome: &Outcome) -> String {
    match outcome {
        Outcome::Failure(reason) => reason.to_string(),
        Outcome::Success => panic!("a success, not a failure"),
    }
}

#[test]
fn the_rover_says_hello_first_then_sends_updates_at_its_rate() {
    let mut rig = rig();
    assert!(matches!(rig.heard.first(), Some(ToExecutive::Hello(h)) if h.name == "rover1"));
    let before = rig.heard.len();
    rig.run_for(Duration::from_secs(1));
    let updates = rig
        .heard_since(before)
        .iter()
        .filter(|m| matches!(m, ToExecutive::Update(_)))
        .count();
    assert!(
        (9..=11).contains(&updates),
        "{updates} updates in 1 s at 10 Hz"
    );
}

#[test]
fn a_new_goto_replaces_the_old_one_at_once() {
    let mut rig = rig();
    rig.say(ToAgent::Goto { x: 2.0, y: 0.0 });
    rig.say(ToAgent::Goto { x: 0.0, y: 2.0 });
    assert_eq!(
        rig.body.commands(),
        [
            BodyCommand::Drive(Point::new(2.0, 0.0)),
            BodyCommand::Drive(Point::new(0.0, 2.0))
        ]
    );
    // Passing the first goal reports nothing; reaching the second does.
    rig.body.place(2.0, 0.0);
    rig.run_for(Duration::from_millis(100));
    assert!(rig.arrivals().is_empty());
    rig.body.place(0.05, 1.95);
    rig.run_for(Duration::from_millis(50));
    assert_eq!(rig.arrivals(), [(0.05, 1.95)]);
    assert_eq!(rig.body.commands().last(), Some(&BodyCommand::Hold));
}

#[test]
fn stop_holds_the_wheels_now_and_the_goto_is_over() {
    let mut rig = rig();
    rig.say(ToAgent::Goto { x: 1.0, y: 0.0 });
    rig.say(ToAgent::Stop);
    assert_eq!(
        rig.body.commands(),
        [BodyCommand::Drive(Point::new(1.0, 0.0)), BodyCommand::Hold]
    );
    rig.body.place(1.0, 0.0);
    rig.run_for(Duration::from_millis(200));
    assert!(rig.arrivals().is_empty(), "a stopped Goto never arrives");
}

#[test]
fn a_silent_link_stops_the_wheels_and_the_old_goto_is_not_resumed() {
    let mut rig = rig();
    rig.say(ToAgent::Goto { x: 3.0, y: 0.0 });
    let drives = rig.body.commands().len();
    // Heartbeats keep the link alive ...
    for _ in 0..5 {
        rig.say(ToAgent::Heartbeat { time_ms: 0 });
        rig.run_for(Duration::from_millis(400));
    }
    assert_eq!(rig.body.commands().len(), drives, "no hold while heard");
    // ... silence for longer than the link timeout holds the wheels.
    let silent_from = rig.now;
    rig.run_for(LINK_TIMEOUT + Duration::from_millis(50));
    assert_eq!(rig.body.commands().last(), Some(&BodyCommand::Hold));
    assert!(rig.agent.mission().link_lost());
    assert!(rig.now - silent_from <= LINK_TIMEOUT + Duration::from_millis(60));
    // The executive is heard again: an Update at once, and no drive.
    let before = rig.heard.len();
    rig.say(ToAgent::Heartbeat { time_ms: 1 });
    assert!(
        rig.heard_since(before)
            .iter()
            .any(|m| matches!(m, ToExecutive::Update(_))),
        "reports at once"
    );
    assert!(!rig.agent.mission().link_lost());
    for _ in 0..5 {
        rig.say(ToAgent::Heartbeat { time_ms: 2 });
        rig.run_for(Duration::from_millis(400));
    }
    let commands = rig.body.commands();
    assert_eq!(
        commands
            .iter()
            .filter(|c| matches!(c, BodyCommand::Drive(_)))
            .count(),
        1
    );
    // Only a new command moves it.
    rig.say(ToAgent::Goto { x: 1.0, y: 1.0 });
    assert_eq!(
        rig.body.commands().last(),
        Some(&BodyCommand::Drive(Point::new(1.0, 1.0)))
    );
}

#[test]
fn an_unknown_task_type_fails_at_once_with_a_reason() {
    let mut rig = rig();
    rig.say(ToAgent::Execute {
        task_type: n("DRILL_ROCK"),
        task: 7,
    });
    let completions = rig.completions();
    assert_eq!(completions.len(), 1, "{completions:?}");
    let (task_type, task, outcome) = &completions[0];
    assert_eq!((task_type.as_str(), *task), ("DRILL_ROCK", 7));
    let reason = failure_reason(outcome);
    assert!(reason.contains("unknown task type DRILL_ROCK"), "{reason}");
    assert!(rig.tasks.0.lock().unwrap().started.is_empty());
}

#[test]
fn a_refused_task_fails_with_its_reason_and_a_known_one_starts_with_the_wheels_held() {
    let mut rig = rig();
    rig.say(ToAgent::Execute {
        task_type: n("ROCK_SAMPLING"),
        task: 3,
    });
    assert_eq!(
        failure_reason(&rig.completions()[0].2),
        "this rover has no arm"
    );
    rig.say(ToAgent::Goto { x: 1.0, y: 0.0 });
    rig.say(ToAgent::Execute {
        task_type: n("WATER_TEST"),
        task: 4,
    });
    assert_eq!(rig.body.commands().last(), Some(&BodyCommand::Hold));
    let started = rig.tasks.0.lock().unwrap().started.clone();
    assert_eq!(started.len(), 1);
    assert_eq!(started[0].kind, TaskKind::Simulated { duration_s: 2.0 });
    // The task ends: its completion goes out and its energy is charged.
    let energy_before = rig.agent.mission().energy();
    rig.tasks.0.lock().unwrap().results.push_back(TaskResult {
        task_type: n("WATER_TEST"),
        task: 4,
        outcome: Outcome::Success,
        image: None,
    });
    rig.run_for(Duration::from_millis(20));
    assert_eq!(
        rig.completions()[1],
        ("WATER_TEST".into(), 4, Outcome::Success)
    );
    assert!((energy_before - rig.agent.mission().energy() - 5.0).abs() < 1e-9);
}

#[test]
fn a_new_goto_cancels_the_task_under_way() {
    let mut rig = rig();
    rig.say(ToAgent::Execute {
        task_type: n("WATER_TEST"),
        task: 9,
    });
    rig.say(ToAgent::Goto { x: 1.0, y: 0.0 });
    assert_eq!(rig.tasks.0.lock().unwrap().cancelled, 1);
    assert_eq!(
        rig.body.commands().last(),
        Some(&BodyCommand::Drive(Point::new(1.0, 0.0)))
    );
}

#[test]
fn a_picture_is_sent_in_chunks_before_its_task_is_reported_done() {
    let mut rig = rig();
    rig.say(ToAgent::Execute {
        task_type: n("TAKE_PICTURE"),
        task: 2,
    });
    let image: Vec<u8> = (0..3000u32).map(|i| (i % 251) as u8).collect();
    rig.tasks.0.lock().unwrap().results.push_back(TaskResult {
        task_type: n("TAKE_PICTURE"),
        task: 2,
        outcome: Outcome::Success,
        image: Some(image.clone()),
    });
    rig.run_for(Duration::from_secs(1));
    let mut reassembler = protocol::image::Reassembler::new(1 << 20, 30_000, 4);
    let mut whole = None;
    let mut done_at = None;
    for (i, message) in rig.heard.iter().enumerate() {
        match message {
            ToExecutive::Image(chunk) => {
                assert!(done_at.is_none(), "a chunk after the completion");
                if let Ok(Some(bytes)) = reassembler.accept(chunk, 0) {
                    whole = Some(bytes);
                }
            }
            ToExecutive::TaskCompletion {
                task: 2, outcome, ..
            } => {
                assert_eq!(outcome, &Outcome::Success);
                done_at = Some(i);
            }
            _ => {}
        }
    }
    assert_eq!(whole.as_deref(), Some(&image[..]));
    assert!(done_at.is_some(), "the task is reported done");
}

#[test]
fn a_fault_is_reported_as_a_task_failure_and_later_commands_are_refused() {
    let mut rig = rig();
    rig.say(ToAgent::Goto { x: 2.0, y: 0.0 });
    rig.body.0.lock().unwrap().fault =
        Some("localisation loop: 5 consecutive hardware errors".into());
    rig.run_for(Duration::from_millis(20));
    let (task_type, task, outcome) = rig.completions()[0].clone();
    assert_eq!((task_type.as_str(), task), (GOTO_TASK_TYPE, NO_TASK));
    assert!(
        failure_reason(&outcome).contains("localisation loop"),
        "{outcome:?}"
    );
    assert_eq!(rig.body.commands().last(), Some(&BodyCommand::Hold));
    let drives = rig.body.commands().len();
    rig.say(ToAgent::Goto { x: 0.0, y: 1.0 });
    rig.say(ToAgent::Execute {
        task_type: n("WATER_TEST"),
        task: 5,
    });
    assert_eq!(
        rig.body.commands().len(),
        drives,
        "nothing moves after a fault"
    );
    let completions = rig.completions();
    assert_eq!(completions.len(), 3);
    assert_eq!(completions[2].1, 5);
    assert!(
        failure_reason(&completions[2].2).starts_with("faulted"),
        "{completions:?}"
    );
}

#[test]
fn a_signed_link_sends_nothing_but_hello_until_the_welcome() {
    let key = Key::new([7; 32]);
    let mut rig = rig_with(Some(key));
    rig.run_for(Duration::from_millis(300));
    let hello = match rig.heard.first() {
        Some(ToExecutive::Hello(hello)) => hello.clone(),
        other => panic!("first {other:?}"),
    };
    assert!(hello.nonce.is_some(), "a signed Hello carries its nonce");
    assert!(rig.heard.iter().all(|m| matches!(m, ToExecutive::Hello(_))));
    rig.executive
        .as_mut()
        .expect("connected")
        .welcome([9; protocol::NONCE_LEN])
        .expect("welcome");
    rig.run_for(Duration::from_millis(300));
    assert!(
        rig.heard
            .iter()
            .any(|m| matches!(m, ToExecutive::Update(_)))
    );
    assert!(rig.agent.link().is_ready());
}

#[test]
fn a_dropped_connection_is_dialled_again_with_a_new_hello() {
    let mut rig = rig();
    rig.executive = None; // the executive's end goes away
    rig.heard.clear();
    rig.run_for(Duration::from_secs(2));
    assert!(
        matches!(rig.heard.first(), Some(ToExecutive::Hello(_))),
        "{:?}",
        rig.heard.first()
    );
}

#[test]
fn a_goto_the_navigation_loop_cannot_drive_fails_and_the_next_goto_is_taken() {
    let mut rig = rig();
    rig.say(ToAgent::Goto { x: 3.0, y: 0.0 });
    rig.body.0.lock().unwrap().drive_failure =
        Some("no path to the goal for 3 cycles: every reachable waypoint was tried".into());
    rig.run_for(Duration::from_millis(20));
    let completions = rig.completions();
    assert_eq!(completions.len(), 1, "reported once: {completions:?}");
    let (task_type, task, outcome) = completions[0].clone();
    assert_eq!((task_type.as_str(), task), (GOTO_TASK_TYPE, NO_TASK));
    let reason = failure_reason(&outcome);
    assert!(reason.starts_with("goto failed: no path"), "{reason}");
    assert_eq!(rig.body.commands().last(), Some(&BodyCommand::Hold));
    assert!(rig.arrivals().is_empty());
    // Not a fault: the next Goto drives.
    rig.body.0.lock().unwrap().drive_failure = None;
    rig.say(ToAgent::Goto { x: 0.0, y: 1.0 });
    assert_eq!(
        rig.body.commands().last(),
        Some(&BodyCommand::Drive(Point::new(0.0, 1.0)))
    );
}
