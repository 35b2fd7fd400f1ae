//! A simulated rover or astronaut as a plain `step(dt, inbox)` struct (thesis 4.1.1-
//! 4.1.2): straight-line motion with Gaussian speed perturbations at random times,
//! task time and energy drawn around their expected values, failures above a
//! threshold, and an astronaut's unexpected events. Seeded, so a run replays exactly
//! from the same inputs.

use protocol::{AstronautStatus, HelpType, Outcome, ToAgent, ToExecutive, Update};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::mission::{SimConfig, SimEvent, SimEventKind};
use crate::planner::scenario::{AgentKind, AgentSpec, TaskSpec};

#[derive(Debug, Clone, PartialEq)]
enum Motion {
    Idle,
    Moving {
        goal: [f64; 2],
    },
    Executing {
        task: u32,
        left_s: f64,
        energy_per_s: f64,
        fails: bool,
    },
}

/// One simulated agent.
#[derive(Debug, Clone)]
pub struct SimAgent {
    spec: AgentSpec,
    tasks: Vec<TaskSpec>,
    cfg: SimConfig,
    /// Task times, failures and approval answers, drawn in command order.
    rng: ChaCha8Rng,
    /// Speed perturbations, drawn on their own so their times do not depend on how
    /// the mission clock is stepped.
    speed_rng: ChaCha8Rng,
    /// An astronaut's unexpected events, likewise.
    events_rng: ChaCha8Rng,
    /// Mission time of the next speed perturbation, s.
    next_perturbation_s: f64,
    /// Mission time of the next unexpected event, s.
    next_event_s: f64,
    /// The agent's own clock: mission time it has simulated up to, s.
    t_s: f64,
    pos: [f64; 2],
    heading: f64,
    speed: f64,
    speed_factor: f64,
    energy: f64,
    motion: Motion,
    events: Vec<SimEvent>,
    help: Option<HelpType>,
    left: bool,
    dead: bool,
    fail_next: bool,
    images_sent: u32,
    answers: Vec<(f64, u32)>,
}

impl SimAgent {
    /// A simulated `spec` that knows the mission's tasks.
    pub fn new(spec: AgentSpec, tasks: Vec<TaskSpec>, cfg: SimConfig) -> Self {
        let seed = cfg.seed ^ fnv1a(spec.id.as_bytes());
        let mut events: Vec<SimEvent> = cfg
            .events
            .iter()
            .filter(|e| e.agent == spec.id)
            .cloned()
            .collect();
        events.sort_by(|a, b| b.at_s.total_cmp(&a.at_s));
        let mut speed_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_0000_0000_0001);
        let mut events_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_0000_0000_0002);
        let next_perturbation_s = exponential(&mut speed_rng, cfg.perturbation_rate_hz);
        let next_event_s = exponential(&mut events_rng, event_rate_hz(&cfg));
        Self {
            speed_rng,
            events_rng,
            next_perturbation_s,
            next_event_s,
            pos: spec.position,
            energy: spec.energy,
            spec,
            tasks,
            cfg,
            rng: ChaCha8Rng::seed_from_u64(seed),
            t_s: 0.0,
            heading: 0.0,
            speed: 0.0,
            speed_factor: 1.0,
            motion: Motion::Idle,
            events,
            help: None,
            left: false,
            dead: false,
            fail_next: false,
            images_sent: 0,
            answers: Vec::new(),
        }
    }

    /// The agent's name, as its Hello says it.
    pub fn id(&self) -> &str {
        &self.spec.id
    }

    /// Whether a scripted `die` event happened: the agent must go silent.
    pub fn is_dead(&self) -> bool {
        self.dead
    }

    /// Mission time the agent has simulated up to, s.
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// Position, m.
    pub fn position(&self) -> [f64; 2] {
        self.pos
    }

    /// Advances by `dt_s` mission seconds after handling `inbox`; returns the messages
    /// to send (arrivals, completions, images, answers), not the periodic update.
    pub fn step(&mut self, dt_s: f64, inbox: &[ToAgent]) -> Vec<ToExecutive> {
        let mut out = Vec::new();
        for m in inbox {
            self.command(m);
        }
        self.t_s += dt_s;
        self.scripted_events();
        self.random_events();
        self.perturb_speed();
        self.advance(dt_s, &mut out);
        let now = self.t_s;
        let (due, later): (Vec<_>, Vec<_>) = self.answers.drain(..).partition(|(t, _)| *t <= now);
        self.answers = later;
        for (_, task) in due {
            let yes = self.rng.random_bool(self.cfg.approval_yes_probability);
            out.push(ToExecutive::Answer { task, yes });
        }
        out
    }

    fn command(&mut self, m: &ToAgent) {
        let frozen = self.left || self.help == Some(HelpType::Emergency);
        match m {
            ToAgent::Goto { x, y } if !frozen => {
                self.motion = Motion::Moving {
                    goal: [f64::from(*x), f64::from(*y)],
                }
            }
            ToAgent::Execute { task, .. } if !frozen => self.start_task(*task),
            ToAgent::Stop => self.motion = Motion::Idle,
            ToAgent::ApprovalRequest { task, .. } => self
                .answers
                .push((self.t_s + self.cfg.answer_delay_s, *task)),
            _ => {}
        }
    }

    fn start_task(&mut self, task: u32) {
        if matches!(self.motion, Motion::Executing { task: t, .. } if t == task) {
            // The same command again after a reconnect: carry on.
            return;
        }
        let Some(spec) = self.tasks.get(task as usize) else {
            return;
        };
        let expected = spec.duration.max(0.0);
        let drawn = gaussian(&mut self.rng, expected, self.cfg.duration_sigma * expected).max(0.0);
        let limit = self.cfg.failure_threshold * expected;
        let unlucky = self.rng.random::<f64>() < self.cfg.failure_probability;
        let fails = std::mem::take(&mut self.fail_next) || drawn > limit || unlucky;
        // Energy is linear in time (thesis 4.1.2): the expected energy at the expected
        // time, proportionally more when the task takes longer.
        let energy_per_s = if expected > 0.0 {
            spec.energy / expected
        } else {
            0.0
        };
        self.motion = Motion::Executing {
            task,
            left_s: if fails {
                drawn.min(limit).max(0.0)
            } else {
                drawn
            },
            energy_per_s,
            fails,
        };
    }

    fn advance(&mut self, dt_s: f64, out: &mut Vec<ToExecutive>) {
        match self.motion.clone() {
            Motion::Idle => self.speed = 0.0,
            Motion::Moving { goal } => {
                let (dx, dy) = (goal[0] - self.pos[0], goal[1] - self.pos[1]);
                let d = dx.hypot(dy);
                self.speed = self.spec.speed * self.speed_factor;
                let step = self.speed * dt_s;
                if d > 1e-9 {
                    self.heading = dy.atan2(dx);
                }
                let moved = step.min(d);
                if d > 1e-9 {
                    self.pos = [self.pos[0] + dx / d * moved, self.pos[1] + dy / d * moved];
                }
                self.energy = (self.energy - moved * self.spec.energy_per_meter).max(0.0);
                if step >= d {
                    self.pos = goal;
                    self.motion = Motion::Idle;
                    self.speed = 0.0;
                    out.push(ToExecutive::Arrived {
                        x: goal[0] as f32,
                        y: goal[1] as f32,
                    });
                }
            }
            Motion::Executing {
                task,
                left_s,
                energy_per_s,
                fails,
            } => {
                self.speed = 0.0;
                let spent = dt_s.min(left_s);
                self.energy = (self.energy - spent * energy_per_s).max(0.0);
                if left_s - dt_s > 0.0 {
                    self.motion = Motion::Executing {
                        task,
                        left_s: left_s - dt_s,
                        energy_per_s,
                        fails,
                    };
                    return;
                }
                self.motion = Motion::Idle;
                self.finish_task(task, fails, out);
            }
        }
    }

    fn finish_task(&mut self, task: u32, fails: bool, out: &mut Vec<ToExecutive>) {
        let Some(spec) = self.tasks.get(task as usize) else {
            return;
        };
        let task_type = protocol::name(&spec.kind).unwrap_or_default();
        if !fails && spec.approval && self.spec.kind == AgentKind::Rover {
            self.images_sent += 1;
            let image = self.images_sent;
            let bytes = super::picture::picture(task);
            if let Ok(chunks) = protocol::image::split(image, &bytes) {
                out.extend(chunks.map(ToExecutive::Image));
            }
        }
        let outcome = if fails {
            let mut reason = heapless::String::new();
            let _ = reason.push_str("took longer than the failure threshold");
            Outcome::Failure(reason)
        } else {
            Outcome::Success
        };
        out.push(ToExecutive::TaskCompletion {
            task_type,
            task,
            outcome,
        });
    }

    fn scripted_events(&mut self) {
        while self.events.last().is_some_and(|e| e.at_s <= self.t_s) {
            let Some(e) = self.events.pop() else { break };
            self.apply(&e.kind);
        }
    }

    fn apply(&mut self, kind: &SimEventKind) {
        let astronaut = self.spec.kind == AgentKind::Astronaut;
        match kind {
            SimEventKind::Emergency if astronaut => {
                self.help = Some(HelpType::Emergency);
                self.motion = Motion::Idle;
            }
            SimEventKind::ToolHelp(c) if astronaut => {
                self.help = protocol::name(c).map(HelpType::Competence);
            }
            SimEventKind::CancelHelp => self.help = None,
            SimEventKind::Leave if astronaut => {
                self.left = true;
                self.motion = Motion::Idle;
            }
            SimEventKind::FailNextTask => self.fail_next = true,
            SimEventKind::Die => self.dead = true,
            _ => {}
        }
    }

    /// An astronaut's unexpected events at Poisson times of the mission clock; one
    /// that comes while the astronaut already needs help or has left is lost.
    fn random_events(&mut self) {
        if self.spec.kind != AgentKind::Astronaut {
            return;
        }
        let rate = event_rate_hz(&self.cfg);
        while self.t_s >= self.next_event_s {
            self.next_event_s += exponential(&mut self.events_rng, rate);
            let pick = self.events_rng.random::<f64>() * rate * 3600.0;
            if self.left || self.help.is_some() {
                continue;
            }
            let c = &self.cfg;
            if pick < c.emergency_rate_per_hour {
                self.apply(&SimEventKind::Emergency);
            } else if pick < c.emergency_rate_per_hour + c.leave_rate_per_hour {
                self.apply(&SimEventKind::Leave);
            } else {
                let c = self
                    .tasks
                    .iter()
                    .flat_map(|t| t.competences.iter())
                    .next()
                    .cloned();
                if let Some(c) = c {
                    self.apply(&SimEventKind::ToolHelp(c));
                }
            }
        }
    }

    /// Gaussian speed perturbations at Poisson times of the mission clock, thesis
    /// 4.1.1: the same seed gives the same perturbations however the clock is stepped.
    fn perturb_speed(&mut self) {
        while self.t_s >= self.next_perturbation_s {
            self.speed_factor =
                gaussian(&mut self.speed_rng, 1.0, self.cfg.speed_sigma).clamp(0.2, 2.0);
            self.next_perturbation_s +=
                exponential(&mut self.speed_rng, self.cfg.perturbation_rate_hz);
        }
    }

    /// The periodic state report.
    pub fn update(&self) -> ToExecutive {
        let astronaut = (self.spec.kind == AgentKind::Astronaut).then(|| AstronautStatus {
            disabled: self.left,
            require_help: self.help.is_some(),
            help: self.help.clone(),
        });
        ToExecutive::Update(Update {
            x: self.pos[0] as f32,
            y: self.pos[1] as f32,
            heading: self.heading as f32,
            speed: self.speed as f32,
            energy: self.energy as f32,
            astronaut,
        })
    }

    /// The first message on a link (the link end adds the session nonce).
    pub fn hello(&self) -> protocol::Hello {
        let mut competences = heapless::Vec::new();
        for c in &self.spec.competences {
            if let Some(n) = protocol::name(c) {
                let _ = competences.push(n);
            }
        }
        protocol::Hello {
            name: protocol::name(&self.spec.id).unwrap_or_default(),
            kind: match self.spec.kind {
                AgentKind::Rover => protocol::AgentKind::Rover,
                AgentKind::Astronaut => protocol::AgentKind::Astronaut,
            },
            competences,
            protocol_version: protocol::PROTOCOL_VERSION,
            nonce: None,
        }
    }
}

/// The total rate of an astronaut's unexpected events, per second.
fn event_rate_hz(cfg: &SimConfig) -> f64 {
    (cfg.emergency_rate_per_hour + cfg.leave_rate_per_hour + cfg.tool_help_rate_per_hour) / 3600.0
}

/// A Poisson process's next interval, s; never, for a zero rate.
fn exponential(rng: &mut ChaCha8Rng, rate_hz: f64) -> f64 {
    if rate_hz.is_nan() || rate_hz <= 0.0 {
        return f64::INFINITY;
    }
    // 1 - U lies in (0, 1]: its logarithm is finite.
    -(1.0 - rng.random::<f64>()).ln() / rate_hz
}

fn gaussian(rng: &mut ChaCha8Rng, mean: f64, sigma: f64) -> f64 {
    match Normal::new(mean, sigma.max(0.0)) {
        Ok(n) => n.sample(rng),
        Err(_) => mean,
    }
}

/// FNV-1a: a stable per-agent seed offset, whatever the platform.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::scenario::AgentSpec;

    fn walker(kind: AgentKind, cfg: SimConfig) -> SimAgent {
        let spec = AgentSpec {
            id: "a0".into(),
            kind,
            position: [0.0, 0.0],
            speed: 1.0,
            energy: 1e6,
            energy_per_meter: 0.0,
            competences: vec!["CAMERA".into()],
            life_support: false,
        };
        SimAgent::new(spec, Vec::new(), cfg)
    }

    /// Steps `a` to mission time `t` in steps of `dt(i)` (the last one cut to fit).
    fn step_to(a: &mut SimAgent, t: f64, dt: &dyn Fn(u32) -> f64, i: &mut u32) {
        while a.t_s < t - 1e-9 {
            *i += 1;
            a.step(dt(*i).min(t - a.t_s), &[]);
        }
    }

    #[test]
    fn speed_perturbations_do_not_depend_on_how_the_clock_is_stepped() {
        let cfg = SimConfig {
            perturbation_rate_hz: 0.5,
            ..SimConfig::default()
        };
        let mut even = walker(AgentKind::Rover, cfg.clone());
        let mut uneven = walker(AgentKind::Rover, cfg);
        // Irregular steps of 1-37 ms, as a loaded machine's wall clock gives them.
        let irregular = |i: u32| f64::from((i * 7919) % 37 + 1) * 1e-3;
        let (mut i, mut j) = (0, 0);
        let mut seen = Vec::new();
        for k in 1..=300 {
            let t = f64::from(k);
            step_to(&mut even, t, &|_| 0.01, &mut i);
            step_to(&mut uneven, t, &irregular, &mut j);
            assert_eq!(even.speed_factor, uneven.speed_factor, "at {t} s");
            assert_eq!(even.next_perturbation_s, uneven.next_perturbation_s);
            seen.push(even.speed_factor);
        }
        seen.dedup();
        assert!(
            seen.len() > 50,
            "{} perturbations in 300 s at 0.5 Hz",
            seen.len()
        );
    }

    #[test]
    fn an_astronauts_first_unexpected_event_comes_at_the_same_mission_time() {
        let cfg = SimConfig {
            emergency_rate_per_hour: 60.0,
            ..SimConfig::default()
        };
        let first_help = |steps: &mut dyn Iterator<Item = f64>| {
            let mut a = walker(AgentKind::Astronaut, cfg.clone());
            for dt in steps {
                a.step(dt, &[]);
                if a.help.is_some() {
                    return Some(a.t_s);
                }
            }
            None
        };
        let even = first_help(&mut (0..1_000_000).map(|_| 0.01)).expect("an emergency");
        let uneven = first_help(&mut (0..1_000_000).map(|i| f64::from((i * 7919) % 37 + 1) * 1e-3))
            .expect("an emergency");
        assert!((even - uneven).abs() < 0.04, "{even} vs {uneven}");
    }

    #[test]
    fn tasks_fail_at_the_configured_rate_whatever_their_time() {
        let cfg = SimConfig {
            failure_probability: 0.25,
            duration_sigma: 0.0,
            ..SimConfig::default()
        };
        let task = TaskSpec {
            id: "t0".into(),
            kind: "TAKE_PICTURE".into(),
            position: [0.0, 0.0],
            competences: Vec::new(),
            duration: 1.0,
            energy: 1.0,
            after: Vec::new(),
            approval: false,
            value: 1.0,
        };
        let mut a = walker(AgentKind::Rover, cfg);
        a.tasks = vec![task];
        let mut failed = 0;
        for _ in 0..2000 {
            a.motion = Motion::Idle;
            a.start_task(0);
            if matches!(a.motion, Motion::Executing { fails: true, .. }) {
                failed += 1;
            }
        }
        // 2000 draws at p = 0.25: 500 expected, sd about 19.
        assert!((420..=580).contains(&failed), "{failed} of 2000 failed");
    }
}
