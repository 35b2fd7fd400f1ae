//! Runs the tasks the state machine starts, each on a thread of its own (a capture
//! blocks on the camera; the agent's loop must not): the picture routine, or a
//! timed stand-in for hardware the rover does not have, logged as such.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::{Name, Outcome};

use super::mission::{TaskStart, reason_text};
use super::picture::PictureRoutine;
use crate::config::TaskKind;
use crate::config::agent::Routine;

/// A task that ended.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskResult {
    /// Its type.
    pub task_type: Name,
    /// Its number.
    pub task: u32,
    /// How it ended.
    pub outcome: Outcome,
    /// The picture it took, to send before the task counts as done.
    pub image: Option<Vec<u8>>,
}

/// What runs tasks for the agent.
pub trait TaskExecutor: Send {
    /// Starts `task`; its result comes from [`TaskExecutor::poll`].
    fn start(&mut self, task: TaskStart);
    /// Asks the task under way to end (it ends with a failure).
    fn cancel(&mut self);
    /// A task that has ended, if any.
    fn poll(&mut self) -> Option<TaskResult>;
}

/// Runs each task on its own thread.
pub struct ThreadExecutor {
    picture: Option<Arc<Mutex<PictureRoutine>>>,
    cancel: Arc<AtomicBool>,
    done_tx: Sender<TaskResult>,
    done_rx: Receiver<TaskResult>,
}

impl ThreadExecutor {
    /// An executor with the picture routine, when the rover has a camera.
    pub fn new(picture: Option<PictureRoutine>) -> Self {
        let (done_tx, done_rx) = channel();
        Self {
            picture: picture.map(|p| Arc::new(Mutex::new(p))),
            cancel: Arc::new(AtomicBool::new(false)),
            done_tx,
            done_rx,
        }
    }
}

impl TaskExecutor for ThreadExecutor {
    fn start(&mut self, task: TaskStart) {
        // Each task has its own cancel flag: cancelling one never reaches the next.
        self.cancel = Arc::new(AtomicBool::new(false));
        let cancel = Arc::clone(&self.cancel);
        let done = self.done_tx.clone();
        let picture = self.picture.clone();
        let spawned = std::thread::Builder::new()
            .name(format!("task-{}", task.task))
            .spawn({
                let task = task.clone();
                move || {
                    let result = run_task(&task, picture.as_deref(), &cancel);
                    let _ = done.send(result);
                }
            });
        if let Err(err) = spawned {
            let _ = self.done_tx.send(failed(
                &task,
                &format!("cannot start the task thread: {err}"),
            ));
        }
    }

    fn cancel(&mut self) {
        self.cancel.store(true, Ordering::Release);
    }

    fn poll(&mut self) -> Option<TaskResult> {
        self.done_rx.try_recv().ok()
    }
}

fn failed(task: &TaskStart, reason: &str) -> TaskResult {
    TaskResult {
        task_type: task.task_type.clone(),
        task: task.task,
        outcome: Outcome::Failure(reason_text(reason)),
        image: None,
    }
}

fn run_task(
    task: &TaskStart,
    picture: Option<&Mutex<PictureRoutine>>,
    cancel: &AtomicBool,
) -> TaskResult {
    match &task.kind {
        TaskKind::Routine(Routine::TakePicture) => {
            let Some(picture) = picture else {
                return failed(task, "this rover has no camera configured");
            };
            let taken = picture
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner())
                .run(cancel);
            match taken {
                Ok(image) => TaskResult {
                    task_type: task.task_type.clone(),
                    task: task.task,
                    outcome: Outcome::Success,
                    image: Some(image),
                },
                Err(err) => failed(task, &err.to_string()),
            }
        }
        TaskKind::Simulated { duration_s } => {
            tracing::info!(
                task_type = %task.task_type,
                task = task.task,
                duration_s,
                "task: simulated (no hardware on this rover), waiting"
            );
            let end = Instant::now() + Duration::from_secs_f64(*duration_s);
            while Instant::now() < end {
                if cancel.load(Ordering::Acquire) {
                    return failed(task, "cancelled");
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            TaskResult {
                task_type: task.task_type.clone(),
                task: task.task,
                outcome: Outcome::Success,
                image: None,
            }
        }
        TaskKind::Refused(reason) => failed(task, reason),
    }
}
