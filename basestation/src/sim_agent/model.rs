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
use crate::scenario::{AgentKind, AgentSpec, TaskSpec};

/// Image bytes a simulated rover sends for an approval task.
const IMAGE_BYTES: usize = 700;
/// Mission seconds a simulated astronaut takes to answer an approval request.
const ANSWER_DELAY_S: f64 = 1.0;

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
    rng: ChaCha8Rng,
    /// Mission time, s.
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
        Self {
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

    /// Agent id.
    pub fn id(&self) -> &str {
        &self.spec.id
    }

    /// Whether a scripted `die` event happened: the agent must go silent.
    pub fn is_dead(&self) -> bool {
        self.dead
    }

    /// Mission time, s.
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
        self.random_events(dt_s);
        self.perturb_speed(dt_s);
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
            ToAgent::ApprovalRequest { task, .. } => {
                self.answers.push((self.t_s + ANSWER_DELAY_S, *task))
            }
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
        let fails = std::mem::take(&mut self.fail_next) || drawn > limit;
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
            let bytes: Vec<u8> = (0..IMAGE_BYTES).map(|i| (i as u32 ^ task) as u8).collect();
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

    fn random_events(&mut self, dt_s: f64) {
        if self.spec.kind != AgentKind::Astronaut || self.left || self.help.is_some() {
            return;
        }
        let per_s = |per_hour: f64| (per_hour / 3600.0 * dt_s).clamp(0.0, 1.0);
        if self
            .rng
            .random_bool(per_s(self.cfg.emergency_rate_per_hour))
        {
            self.apply(&SimEventKind::Emergency);
        } else if self.rng.random_bool(per_s(self.cfg.leave_rate_per_hour)) {
            self.apply(&SimEventKind::Leave);
        } else if self
            .rng
            .random_bool(per_s(self.cfg.tool_help_rate_per_hour))
        {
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

    /// Gaussian speed perturbations at random (Poisson) times, thesis 4.1.1.
    fn perturb_speed(&mut self, dt_s: f64) {
        let p = (self.cfg.perturbation_rate_hz * dt_s).clamp(0.0, 1.0);
        if self.rng.random_bool(p) {
            self.speed_factor = gaussian(&mut self.rng, 1.0, self.cfg.speed_sigma).clamp(0.2, 2.0);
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

    /// The first message on a link.
    pub fn hello(&self) -> ToExecutive {
        let mut competences = heapless::Vec::new();
        for c in &self.spec.competences {
            if let Some(n) = protocol::name(c) {
                let _ = competences.push(n);
            }
        }
        ToExecutive::Hello(protocol::Hello {
            name: protocol::name(&self.spec.id).unwrap_or_default(),
            kind: match self.spec.kind {
                AgentKind::Rover => protocol::AgentKind::Rover,
                AgentKind::Astronaut => protocol::AgentKind::Astronaut,
            },
            competences,
            protocol_version: protocol::PROTOCOL_VERSION,
        })
    }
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
