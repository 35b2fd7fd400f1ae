//! One agent step after another: the link's messages into the state machine, its
//! effects out to the body, the tasks and the link, images paced onto the link.
//! [`Agent::step`] takes the time as an argument, so the tests drive it over the
//! in-memory transport with a fake body and no real clock.

use std::collections::VecDeque;
use std::time::Duration;

use protocol::{ImageChunk, Name, Outcome, ToExecutive};

use super::body::RoverBody;
use super::link::{Connector, LinkClient, LinkEvent, SendError};
use super::mission::{Effect, Mission};
use super::tasks::TaskExecutor;

/// Task completions kept while no link is up, oldest dropped first.
const MAX_WAITING_COMPLETIONS: usize = 16;

/// A picture going out, then its task's completion.
struct ImageOut {
    chunks: VecDeque<ImageChunk>,
    task_type: Name,
    task: u32,
}

/// The mission agent: link, state machine, body and tasks.
pub struct Agent<C: Connector, B: RoverBody, X: TaskExecutor> {
    link: LinkClient<C>,
    mission: Mission,
    body: B,
    tasks: X,
    images: VecDeque<ImageOut>,
    image_bytes_per_s: f64,
    image_credit: f64,
    last_step: Option<Duration>,
    next_image_id: u32,
    waiting: VecDeque<ToExecutive>,
}

impl<C: Connector, B: RoverBody, X: TaskExecutor> Agent<C, B, X> {
    /// An agent over its parts; pictures go out at `image_bytes_per_s`.
    pub fn new(
        link: LinkClient<C>,
        mission: Mission,
        body: B,
        tasks: X,
        image_bytes_per_s: f64,
    ) -> Self {
        Self {
            link,
            mission,
            body,
            tasks,
            images: VecDeque::new(),
            image_bytes_per_s,
            image_credit: 0.0,
            last_step: None,
            next_image_id: 1,
            waiting: VecDeque::new(),
        }
    }

    /// The state machine, for status and tests.
    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// The body, for tests.
    pub fn body(&self) -> &B {
        &self.body
    }

    /// The link, for status and tests.
    pub fn link(&self) -> &LinkClient<C> {
        &self.link
    }

    /// One step at `now`.
    pub fn step(&mut self, now: Duration) {
        let dt_s = self
            .last_step
            .replace(now)
            .map_or(0.0, |last| now.saturating_sub(last).as_secs_f64());
        let messages = self.link.poll(now);
        for event in self.link.take_events() {
            if event == LinkEvent::Connected {
                self.mission.on_link_up(now);
            }
        }
        for message in messages {
            let effects = self.mission.on_message(now, message);
            self.apply(now, effects);
        }
        while let Some(result) = self.tasks.poll() {
            match result.image {
                Some(image) => self.queue_image(&image, result.task_type, result.task),
                None => {
                    let effects =
                        self.mission
                            .on_task_done(&result.task_type, result.task, result.outcome);
                    self.apply(now, effects);
                }
            }
        }
        self.body.step();
        let observation = self.body.observe(now);
        let effects = self.mission.tick(&observation);
        self.apply(now, effects);
        self.send_waiting(now);
        self.send_images(now, dt_s);
    }

    /// The end of the run: the task under way is cancelled and reported, the
    /// wheels held, and a last Update sent if the link is up (the protocol has no
    /// goodbye message; the connection then closes with the process).
    pub fn say_goodbye(&mut self, now: Duration) {
        self.body.hold();
        self.tasks.cancel();
        let observation = self.body.observe(now);
        let _ = self.mission.tick(&observation);
        let update = ToExecutive::Update(self.mission.update());
        if self.link.send(now, &update).is_ok() {
            tracing::info!("goodbye: last Update sent");
        }
    }

    fn apply(&mut self, now: Duration, effects: Vec<Effect>) {
        for effect in effects {
            match effect {
                Effect::Drive { goal } => self.body.drive_to(goal),
                Effect::Hold => self.body.hold(),
                Effect::StartTask(task) => self.tasks.start(task),
                Effect::CancelTask => self.tasks.cancel(),
                Effect::Send(message) => self.send(now, message),
            }
        }
    }

    fn send(&mut self, now: Duration, message: ToExecutive) {
        match self.link.send(now, &message) {
            Ok(()) => {}
            // Updates are only worth their moment; a completion must get there.
            Err(err) => {
                if let ToExecutive::TaskCompletion { task, .. } = &message {
                    tracing::warn!(task, %err, "link down: the task's completion waits for it");
                    if self.waiting.len() == MAX_WAITING_COMPLETIONS {
                        self.waiting.pop_front();
                    }
                    self.waiting.push_back(message);
                } else if !matches!(err, SendError::Down | SendError::NoSession) {
                    tracing::debug!(%err, "message not sent");
                }
            }
        }
    }

    fn send_waiting(&mut self, now: Duration) {
        while self.link.is_ready() {
            let Some(message) = self.waiting.pop_front() else {
                break;
            };
            if self.link.send(now, &message).is_err() {
                self.waiting.push_front(message);
                break;
            }
        }
    }

    fn queue_image(&mut self, image: &[u8], task_type: Name, task: u32) {
        let id = self.next_image_id;
        self.next_image_id = self.next_image_id.wrapping_add(1).max(1);
        match protocol::image::split(id, image) {
            Ok(chunks) => {
                let chunks: VecDeque<ImageChunk> = chunks.collect();
                tracing::info!(
                    task,
                    image = id,
                    bytes = image.len(),
                    chunks = chunks.len(),
                    "picture: sending"
                );
                self.images.push_back(ImageOut {
                    chunks,
                    task_type,
                    task,
                });
            }
            Err(err) => {
                let effects = self.mission.on_task_done(
                    &task_type,
                    task,
                    Outcome::Failure(super::mission::reason_text(&err.to_string())),
                );
                self.pending_effects(effects);
            }
        }
    }

    /// Effects produced outside a step's time (queued sends go out next step).
    fn pending_effects(&mut self, effects: Vec<Effect>) {
        for effect in effects {
            if let Effect::Send(message) = effect {
                self.waiting.push_back(message);
            }
        }
    }

    /// Sends the chunks this step's share of the image rate allows; a picture's
    /// task is reported done once its last chunk is out.
    fn send_images(&mut self, now: Duration, dt_s: f64) {
        if self.images.is_empty() || !self.link.is_ready() {
            self.image_credit = 0.0;
            return;
        }
        let chunk_bytes = protocol::message::IMAGE_CHUNK_LEN as f64;
        // At most a quarter second's worth banked (and never less than a chunk,
        // or a slow radio's rate would never add up to one).
        let cap = (self.image_bytes_per_s / 4.0).max(chunk_bytes);
        self.image_credit = (self.image_credit + dt_s * self.image_bytes_per_s).min(cap);
        while self.image_credit >= chunk_bytes {
            let Some(out) = self.images.front_mut() else {
                break;
            };
            let Some(chunk) = out.chunks.pop_front() else {
                let done = self.images.pop_front();
                if let Some(done) = done {
                    let effects =
                        self.mission
                            .on_task_done(&done.task_type, done.task, Outcome::Success);
                    self.apply(now, effects);
                }
                continue;
            };
            if self
                .link
                .send(now, &ToExecutive::Image(chunk.clone()))
                .is_err()
            {
                // The link went down: the chunk goes again when it is back.
                out.chunks.push_front(chunk);
                break;
            }
            self.image_credit -= chunk_bytes;
        }
        // A picture whose last chunk went out this step is done now.
        if self.images.front().is_some_and(|out| out.chunks.is_empty())
            && let Some(done) = self.images.pop_front()
        {
            let effects = self
                .mission
                .on_task_done(&done.task_type, done.task, Outcome::Success);
            self.apply(now, effects);
        }
    }
}
