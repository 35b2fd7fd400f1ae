//! The SV203 line on a thread of its own: the control loop sets targets and goes
//! on, the writer spends the wire time.
//!
//! [`Sv203::send_line`] blocks for a line's wire time and the board's gap (about
//! 13 ms for a short line at 9600 baud, 80 ms for all ten moving servos). Called
//! from the control loop, that time was the loop's: its period depended on the
//! line. Here the loop only sets the newest targets in the rate-aware
//! [`OutputScheduler`] (a few microseconds under a lock) and wakes the writer,
//! which steps the scheduler with the real time since its last step and writes
//! the lines it plans. What does not fit is coalesced, as before: the wire never
//! carries a backlog, and the loop's period no longer depends on the line.
//!
//! A stop ([`ServoHandle::send_now`]) does not wait for the scheduler's budget: it
//! takes the line after the line being written (at most one line, ~25 ms) and
//! cancels whatever else the writer had planned from older targets, so nothing
//! planned before the stop can reach the boards after it.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use embedded_hal::delay::DelayNs;
use embedded_hal_nb::serial::{Read, Write};

use crate::drivers::sv203::{
    MAX_LINE_CHARS, OutputScheduler, ServoAddress, ServoPosition, StepReport, Sv203, Sv203Error,
};

/// How long the writer sleeps with nothing to send before it steps the scheduler
/// again (for its idle-time refresh of old targets).
const IDLE_POLL: Duration = Duration::from_millis(50);
/// How long it waits for wire-time credit when targets are pending but the budget
/// does not cover a line yet.
const CREDIT_POLL: Duration = Duration::from_millis(2);
/// How long it waits after a failed write before trying the line again (the port
/// is reopened by path on the next write, which must not spin).
const RETRY_AFTER_FAILURE: Duration = Duration::from_millis(100);

/// How the line has been doing, for the control loop's error count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterHealth<E> {
    /// Lines written.
    pub lines: u64,
    /// Writes that failed.
    pub failures: u64,
    /// Failed writes since the last one that went out.
    pub consecutive_failures: u32,
    /// The last failure.
    pub last_error: Option<Sv203Error<E>>,
}

impl<E> Default for WriterHealth<E> {
    fn default() -> Self {
        Self {
            lines: 0,
            failures: 0,
            consecutive_failures: 0,
            last_error: None,
        }
    }
}

struct Line<S, D, E> {
    boards: Mutex<Sv203<S, D>>,
    scheduler: Mutex<OutputScheduler>,
    wake: Condvar,
    /// Bumped by every urgent send: lines planned before it are not written.
    urgent: AtomicU64,
    health: Mutex<WriterHealth<E>>,
    running: AtomicBool,
    /// Wire time of a full line, gap included, µs.
    full_line_us: f64,
}

/// The servo line with its writer thread; stops the thread when dropped.
pub struct ServoWriter<S, D>
where
    S: Read<u8> + Write<u8>,
{
    handle: ServoHandle<S, D>,
    thread: Option<JoinHandle<()>>,
}

/// What the loops and tasks use to reach the line; cheap to clone.
pub struct ServoHandle<S, D>
where
    S: Read<u8> + Write<u8>,
{
    line: Arc<Line<S, D, S::Error>>,
}

impl<S, D> Clone for ServoHandle<S, D>
where
    S: Read<u8> + Write<u8>,
{
    fn clone(&self) -> Self {
        Self {
            line: Arc::clone(&self.line),
        }
    }
}

impl<S, D> ServoWriter<S, D>
where
    S: Read<u8> + Write<u8> + Send + 'static,
    S::Error: Copy + Send + 'static,
    D: DelayNs + Send + 'static,
{
    /// Starts the writer on `boards`, scheduling with `scheduler`.
    pub fn start(boards: Sv203<S, D>, scheduler: OutputScheduler) -> std::io::Result<Self> {
        let full_line_us = boards.config().line_cost_us(MAX_LINE_CHARS);
        let line = Arc::new(Line {
            full_line_us,
            boards: Mutex::new(boards),
            scheduler: Mutex::new(scheduler),
            wake: Condvar::new(),
            urgent: AtomicU64::new(0),
            health: Mutex::new(WriterHealth::default()),
            running: AtomicBool::new(true),
        });
        let for_thread = Arc::clone(&line);
        let thread = std::thread::Builder::new()
            .name("sv203-writer".into())
            .spawn(move || write_loop(&for_thread))?;
        Ok(Self {
            handle: ServoHandle { line },
            thread: Some(thread),
        })
    }
}

impl<S, D> ServoWriter<S, D>
where
    S: Read<u8> + Write<u8>,
{
    /// A handle on the line.
    pub fn handle(&self) -> ServoHandle<S, D> {
        self.handle.clone()
    }
}

impl<S, D> Drop for ServoWriter<S, D>
where
    S: Read<u8> + Write<u8>,
{
    fn drop(&mut self) {
        self.handle.line.running.store(false, Ordering::Release);
        self.handle.line.wake.notify_all();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl<S, D> ServoHandle<S, D>
where
    S: Read<u8> + Write<u8>,
    S::Error: Copy,
    D: DelayNs,
{
    /// Sets targets with the scheduler locked (`set` is called once), then wakes
    /// the writer; returns what `set` returned.
    pub fn set_targets<T>(&self, set: impl FnOnce(&mut OutputScheduler) -> T) -> T {
        let result = set(&mut lock(&self.line.scheduler));
        self.line.wake.notify_one();
        result
    }

    /// Sends `moves` now, outside the scheduler's budget, and keeps them as the
    /// servos' targets; lines the writer planned before are dropped (and their
    /// targets sent again later). Returns once the moves are on the wire.
    pub fn send_now(
        &self,
        moves: &[(ServoAddress, ServoPosition)],
    ) -> Result<(), Sv203Error<S::Error>> {
        self.line.urgent.fetch_add(1, Ordering::AcqRel);
        // Lock order: boards, then scheduler (as the writer).
        let mut boards = lock(&self.line.boards);
        {
            let mut scheduler = lock(&self.line.scheduler);
            for &(address, position) in moves {
                scheduler.set_target::<S::Error>(address, position)?;
            }
        }
        let sent = boards.move_servos(moves).map(drop);
        drop(boards);
        record_in(&self.line, &sent);
        sent
    }

    /// How the line has been doing.
    pub fn health(&self) -> WriterHealth<S::Error> {
        *lock(&self.line.health)
    }
}

/// The writer thread: step the scheduler, write what it plans, repeat.
fn write_loop<S, D>(line: &Line<S, D, S::Error>)
where
    S: Read<u8> + Write<u8>,
    S::Error: Copy,
    D: DelayNs,
{
    let mut last_step = Instant::now();
    while line.running.load(Ordering::Acquire) {
        let Some((report, epoch)) = next_lines(line, &mut last_step) else {
            return;
        };
        for planned in &report.lines {
            let mut boards = lock(&line.boards);
            if line.urgent.load(Ordering::Acquire) != epoch {
                // A stop went out after these were planned: their targets may be
                // older than the stop, so they are not written; whatever they held
                // that is still current goes again from the scheduler.
                lock(&line.scheduler).resend_all();
                break;
            }
            let sent = boards.send_line(planned);
            drop(boards);
            record_in(line, &sent);
            if sent.is_err() {
                // The scheduler counted these targets as sent; lost on the wire,
                // they must go again as soon as the line is back.
                lock(&line.scheduler).resend_all();
                let guard = lock(&line.scheduler);
                let _ = line.wake.wait_timeout(guard, RETRY_AFTER_FAILURE);
                break;
            }
        }
    }
}

/// Waits until the scheduler plans lines; `None` once the writer is to stop.
fn next_lines<S, D, E>(line: &Line<S, D, E>, last_step: &mut Instant) -> Option<(StepReport, u64)> {
    let mut scheduler = lock(&line.scheduler);
    loop {
        if !line.running.load(Ordering::Acquire) {
            return None;
        }
        let now = Instant::now();
        let dt_us = (now - *last_step).as_secs_f64() * 1e6;
        // Targets wait until a full line's credit is in, so they go out packed
        // several to a line rather than one per line as soon as one fits (each
        // line costs its board prefix and the board's gap).
        let credit = scheduler.credit_us() + scheduler.budget_us(dt_us);
        let short_us = line.full_line_us - credit;
        if scheduler.pending() > 1 && short_us > 0.0 && dt_us < line.full_line_us {
            let wait_us = short_us / scheduler.budget_us(1.0).max(1e-3);
            let wait = Duration::from_secs_f64((wait_us / 1e6).clamp(1e-4, 0.05));
            scheduler = line
                .wake
                .wait_timeout(scheduler, wait)
                .unwrap_or_else(|p| p.into_inner())
                .0;
            continue;
        }
        *last_step = now;
        let epoch = line.urgent.load(Ordering::Acquire);
        let report = scheduler.step(dt_us);
        if !report.lines.is_empty() {
            return Some((report, epoch));
        }
        let wait = if report.pending > 0 {
            CREDIT_POLL
        } else {
            IDLE_POLL
        };
        scheduler = line
            .wake
            .wait_timeout(scheduler, wait)
            .unwrap_or_else(|p| p.into_inner())
            .0;
    }
}

fn record_in<S, D, E: Copy>(line: &Line<S, D, E>, result: &Result<(), Sv203Error<E>>) {
    let mut health = lock(&line.health);
    match result {
        Ok(()) => {
            health.lines += 1;
            health.consecutive_failures = 0;
        }
        Err(e) => {
            health.failures += 1;
            health.consecutive_failures = health.consecutive_failures.saturating_add(1);
            health.last_error = Some(*e);
        }
    }
}

fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use embedded_hal_nb::serial::ErrorType;

    use super::*;
    use crate::drivers::mock::MockError;
    use crate::drivers::serial::StdDelay;
    use crate::drivers::sv203::{
        BoardId, DriveCalibration, SchedulerConfig, ServoId, SpeedLevel, SteeringCalibration,
        Sv203Config,
    };
    use crate::runtime::adapters::ServoActuator;
    use crate::runtime::hardware::{DriveActuator, DriveCommand};

    /// A serial line whose written bytes the test can read while the writer owns
    /// it, and which can be cut.
    #[derive(Clone, Default)]
    struct Wire {
        written: Arc<Mutex<Vec<u8>>>,
        cut: Arc<AtomicBool>,
    }

    impl ErrorType for Wire {
        type Error = MockError;
    }

    impl Read<u8> for Wire {
        fn read(&mut self) -> nb::Result<u8, MockError> {
            Err(nb::Error::WouldBlock)
        }
    }

    impl Write<u8> for Wire {
        fn write(&mut self, word: u8) -> nb::Result<(), MockError> {
            if self.cut.load(Ordering::Acquire) {
                return Err(nb::Error::Other(MockError));
            }
            lock(&self.written).push(word);
            Ok(())
        }

        fn flush(&mut self) -> nb::Result<(), MockError> {
            Ok(())
        }
    }

    impl Wire {
        fn text(&self) -> String {
            String::from_utf8_lossy(&lock(&self.written)).into_owned()
        }
    }

    fn at(board: u8, servo: u8) -> ServoAddress {
        ServoAddress {
            board: BoardId(board),
            servo: ServoId::new(servo).expect("servo 1-8"),
        }
    }

    fn actuator(wire: &Wire) -> ServoActuator<Wire, StdDelay> {
        let drive: Vec<_> = (1..=6).map(|n| at(1, n)).collect();
        let steering: Vec<_> = (1..=4).map(|n| at(2, n)).collect();
        let all: Vec<_> = drive.iter().chain(&steering).copied().collect();
        let scheduler =
            OutputScheduler::new::<MockError>(SchedulerConfig::default(), &all).expect("map");
        let boards = Sv203::new(wire.clone(), StdDelay, Sv203Config::default());
        ServoActuator::new(
            boards,
            scheduler,
            drive,
            steering,
            DriveCalibration::default(),
            vec![SteeringCalibration::default(); 4],
        )
        .expect("actuator")
    }

    fn cruise() -> DriveCommand {
        DriveCommand {
            wheel_levels: [SpeedLevel::new(4).expect("level"); 6],
            steering_rad: [0.2, 0.2, -0.2, -0.2],
        }
    }

    #[test]
    fn apply_returns_before_the_line_has_carried_the_command() {
        let wire = Wire::default();
        let mut servos = actuator(&wire);
        let started = Instant::now();
        servos.apply(&cruise()).expect("targets set");
        let took = started.elapsed();
        // Ten servos are about 80 ms of wire time at 9600 baud; setting them is not.
        assert!(took < Duration::from_millis(10), "apply took {took:?}");
        std::thread::sleep(Duration::from_millis(400));
        let text = wire.text();
        for servo in 1..=6 {
            assert!(text.contains(&format!("SV{servo}M152")), "{text:?}");
        }
    }

    #[test]
    fn nothing_planned_before_a_stop_reaches_the_wire_after_it() {
        let wire = Wire::default();
        let mut servos = actuator(&wire);
        for _ in 0..20 {
            servos.apply(&cruise()).expect("targets set");
            servos.stop_all().expect("stop sent");
            std::thread::sleep(Duration::from_millis(15));
        }
        std::thread::sleep(Duration::from_millis(300));
        let text = wire.text();
        // The last move of every drive servo is its stop (position 128), after
        // cruise moves (152) that did go out.
        let board1: String = text
            .split('\r')
            .filter(|line| line.starts_with("BD1"))
            .collect::<Vec<_>>()
            .join("\r");
        for servo in 1..=6 {
            let last_cruise = board1.rfind(&format!("SV{servo}M152"));
            let last_stop = board1.rfind(&format!("SV{servo}M128"));
            assert!(last_cruise.is_some(), "servo {servo}: {board1:?}");
            assert!(last_stop > last_cruise, "servo {servo}: {board1:?}");
        }
    }

    #[test]
    fn a_dead_line_is_reported_to_the_control_loop_and_its_stop_fails() {
        let wire = Wire::default();
        let mut servos = actuator(&wire);
        wire.cut.store(true, Ordering::Release);
        servos
            .apply(&cruise())
            .expect("the first targets are only set");
        std::thread::sleep(Duration::from_millis(50));
        let err = servos.apply(&cruise()).expect_err("the writer failed");
        assert!(err.to_string().contains("sv203"), "{err}");
        assert!(servos.stop_all().is_err());
        wire.cut.store(false, Ordering::Release);
        servos.stop_all().expect("the line is back");
        std::thread::sleep(Duration::from_millis(300));
        servos.apply(&cruise()).expect("healthy again");
    }
}
