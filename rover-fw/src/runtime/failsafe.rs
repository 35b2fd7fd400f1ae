//! The failsafe stop: any loop (or the agent) can stop every wheel at once, without
//! waiting for the control loop's next cycle, and the record of what it did is true.
//!
//! Two ways to hold the wheels:
//! - a **fault** ([`Failsafe::trigger`]) latches for good, with its reason: a device
//!   that keeps failing, a loop that panicked or overran, encoders that stall;
//! - a **hold** ([`Failsafe::hold`]) keeps the wheels stopped without a fault (the end
//!   of a drive, a Stop from the executive, a silent link) and is lifted by
//!   [`Failsafe::release`] when the next command comes.
//!
//! A stop is only as good as the line that carries it: the SV203 boards keep their
//! last targets when their line dies, so a stop that could not be sent leaves the
//! rover driving. The failsafe therefore records whether its last stop reached the
//! boards ([`StopRecord`]), the control loop sends it again every cycle until one
//! does, and every report says which it was.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use serde::Serialize;

use super::hardware::{DriveActuator, HardwareError};
use crate::nav::encoder_stall::Stall;

/// Object-safe stop for the failsafe path.
trait StopWheels: Send {
    fn stop_wheels(&mut self) -> Result<(), HardwareError>;
}

impl<A: DriveActuator> StopWheels for A {
    fn stop_wheels(&mut self) -> Result<(), HardwareError> {
        self.stop_all()
    }
}

/// Why the failsafe stopped the rover.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FailsafeReason {
    /// A loop's hardware reads or writes failed this many cycles in a row.
    #[error("{loop_name} loop: {count} consecutive hardware errors, last: {last}")]
    HardwareErrors {
        /// The loop.
        loop_name: &'static str,
        /// Consecutive failed cycles.
        count: u32,
        /// The last error's message: hardware errors are trait objects (any
        /// driver's, or a fake's), so their text is what a status report keeps.
        last: String,
    },
    /// A loop's thread panicked.
    #[error("{0} loop panicked")]
    Panicked(&'static str),
    /// The encoders measured (next to) no travel while the wheels were driven.
    #[error("{0}")]
    EncoderStall(Stall),
    /// A loop overran its period in every cycle for longer than allowed.
    #[error("{loop_name} loop overran its period for {overrunning_s:.1} s (limit {limit_s:.1} s)")]
    Overrun {
        /// The loop.
        loop_name: &'static str,
        /// How long it has been overrunning, s.
        overrunning_s: f64,
        /// The configured limit, s.
        limit_s: f64,
    },
}

/// A status report carries the reason as its message.
impl Serialize for FailsafeReason {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

/// Whether the last stop the failsafe sent reached the servo boards.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopRecord {
    /// No stop has been asked for yet.
    NotAsked,
    /// The last stop went out on the line.
    Sent {
        /// Stops tried until one went out.
        attempts: u32,
    },
    /// No stop has gone out: the wheels keep whatever the boards last received.
    NotSent {
        /// Stops tried so far.
        attempts: u32,
        /// Why the last one failed.
        error: String,
    },
}

impl StopRecord {
    /// True when the last stop reached the boards.
    pub fn is_sent(&self) -> bool {
        matches!(self, Self::Sent { .. })
    }
}

impl std::fmt::Display for StopRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotAsked => f.write_str("no stop asked for"),
            Self::Sent { attempts: 1 } => f.write_str("the stop was sent"),
            Self::Sent { attempts } => write!(f, "the stop was sent at attempt {attempts}"),
            Self::NotSent { attempts, error } => write!(
                f,
                "the stop could not be sent ({attempts} attempts, last: {error}) - the wheels may still be turning"
            ),
        }
    }
}

/// The failsafe: latched faults, lifted holds, and the record of the stop.
pub struct Failsafe {
    actuator: Arc<Mutex<dyn StopWheels>>,
    reason: Mutex<Option<FailsafeReason>>,
    stop: Mutex<StopRecord>,
    triggered: AtomicBool,
    held: AtomicBool,
}

impl Failsafe {
    /// A failsafe stopping the wheels through `actuator` (shared with the control loop).
    pub fn new<A: DriveActuator + 'static>(actuator: Arc<Mutex<A>>) -> Self {
        Self {
            actuator,
            reason: Mutex::new(None),
            stop: Mutex::new(StopRecord::NotAsked),
            triggered: AtomicBool::new(false),
            held: AtomicBool::new(false),
        }
    }

    /// Latches a fault and stops every wheel now; the first reason is kept.
    pub fn trigger(&self, reason: FailsafeReason) {
        if !self.triggered.swap(true, Ordering::AcqRel) {
            tracing::error!(%reason, "failsafe: stopping all wheels");
            *lock(&self.reason) = Some(reason);
        }
        self.stop_now();
    }

    /// Sends the stop to every wheel now and records whether it went out. Callers
    /// that need the wheels to stay stopped latch first ([`Failsafe::trigger`],
    /// [`Failsafe::hold`]), so that a control cycle under way cannot restart them.
    pub fn stop_now(&self) -> bool {
        let result = lock(&self.actuator).stop_wheels();
        let mut record = lock(&self.stop);
        let attempts = match &*record {
            // A new stop after one that went out counts from 1 again.
            StopRecord::NotAsked | StopRecord::Sent { .. } => 1,
            StopRecord::NotSent { attempts, .. } => attempts.saturating_add(1),
        };
        match result {
            Ok(()) => {
                if attempts > 1 {
                    tracing::warn!(attempts, "failsafe: the stop went out at last");
                }
                *record = StopRecord::Sent { attempts };
                true
            }
            Err(err) => {
                if attempts == 1 {
                    tracing::error!(%err, "failsafe: the stop command itself failed - the wheels may still be turning; retrying every control cycle");
                }
                *record = StopRecord::NotSent {
                    attempts,
                    error: err.to_string(),
                };
                false
            }
        }
    }

    /// While the wheels are held and the last stop did not go out, tries it again
    /// (the control loop calls this every cycle); true when the wheels are known
    /// stopped.
    pub fn retry_stop(&self) -> bool {
        if !self.holds_wheels() {
            return false;
        }
        if lock(&self.stop).is_sent() {
            return true;
        }
        self.stop_now()
    }

    /// Keeps every wheel stopped without a fault, until [`Failsafe::release`].
    /// Latched before the stop, like [`Failsafe::trigger`].
    pub fn hold(&self) -> bool {
        self.held.store(true, Ordering::Release);
        self.stop_now()
    }

    /// The end of a drive: a hold that is never released.
    pub fn halt(&self) {
        self.hold();
    }

    /// Lifts a hold so commands reach the wheels again; a latched fault stays.
    pub fn release(&self) {
        self.held.store(false, Ordering::Release);
    }

    /// True while held (not counting a fault).
    pub fn is_halted(&self) -> bool {
        self.held.load(Ordering::Acquire)
    }

    /// True while triggered or held: no command but stop may reach the wheels.
    pub fn holds_wheels(&self) -> bool {
        self.is_triggered() || self.is_halted()
    }

    /// True once triggered.
    pub fn is_triggered(&self) -> bool {
        self.triggered.load(Ordering::Acquire)
    }

    /// Why it was triggered.
    pub fn reason(&self) -> Option<FailsafeReason> {
        lock(&self.reason).clone()
    }

    /// Whether the last stop reached the boards.
    pub fn stop_record(&self) -> StopRecord {
        lock(&self.stop).clone()
    }
}

/// Locks a failsafe mutex; a panic elsewhere must never keep the failsafe from
/// stopping the wheels.
fn lock<T: ?Sized>(mutex: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::hardware::DriveCommand;

    /// Servo boards whose line can be cut and restored.
    #[derive(Default)]
    struct Line {
        cut: bool,
        stops_sent: u32,
    }

    impl DriveActuator for Line {
        fn apply(&mut self, _command: &DriveCommand) -> Result<(), HardwareError> {
            Ok(())
        }

        fn stop_all(&mut self) -> Result<(), HardwareError> {
            if self.cut {
                return Err("serial port is gone".into());
            }
            self.stops_sent += 1;
            Ok(())
        }
    }

    fn failsafe(cut: bool) -> (Arc<Mutex<Line>>, Failsafe) {
        let line = Arc::new(Mutex::new(Line { cut, stops_sent: 0 }));
        (Arc::clone(&line), Failsafe::new(line))
    }

    #[test]
    fn a_stop_that_cannot_be_sent_is_recorded_as_not_sent() {
        let (_, failsafe) = failsafe(true);
        failsafe.trigger(FailsafeReason::Panicked("control"));
        let record = failsafe.stop_record();
        assert!(
            matches!(&record, StopRecord::NotSent { attempts: 1, error } if error.contains("gone")),
            "{record:?}"
        );
        assert!(record.to_string().contains("could not be sent"), "{record}");
    }

    #[test]
    fn the_stop_is_retried_until_the_line_carries_it() {
        let (line, failsafe) = failsafe(true);
        failsafe.trigger(FailsafeReason::Panicked("control"));
        assert!(!failsafe.retry_stop());
        line.lock().unwrap().cut = false;
        assert!(failsafe.retry_stop());
        assert_eq!(failsafe.stop_record(), StopRecord::Sent { attempts: 3 });
        // Once out, it is not sent again every cycle.
        assert!(failsafe.retry_stop());
        assert_eq!(line.lock().unwrap().stops_sent, 1);
    }

    #[test]
    fn a_hold_is_released_but_a_fault_stays() {
        let (_, failsafe) = failsafe(false);
        assert!(failsafe.hold());
        assert!(failsafe.holds_wheels() && !failsafe.is_triggered());
        failsafe.release();
        assert!(!failsafe.holds_wheels());
        failsafe.trigger(FailsafeReason::Panicked("goal"));
        failsafe.release();
        assert!(failsafe.holds_wheels());
        // Nothing held: there is no stop to retry.
        let (_, idle) = self::failsafe(true);
        assert!(!idle.retry_stop());
        assert_eq!(idle.stop_record(), StopRecord::NotAsked);
    }
}
