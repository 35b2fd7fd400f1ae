//! Rate-aware output scheduling for the servo line.
//!
//! At 9600 baud a character takes ~1.04 ms and every line costs the board a ~3 ms
//! gap (devices.md §1), so the line, not the CPU, limits the control loop (thesis
//! §5.2.1: ~10 Hz). The scheduler is a plain `step(dt)` struct: the loop sets
//! targets, each step earns `dt * line_share` of wire time, and only servos whose
//! target changed are packed into lines that fit that budget. Targets that cannot
//! go out this cycle stay pending and are overwritten by newer ones (coalesced), so
//! what reaches the boards is always the newest target and the wire never carries a
//! backlog: command-to-actuation latency stays bounded however fast the loop runs.

use heapless::Vec;

use super::Sv203Config;
use super::command::{Command, Line, MAX_LINE_CHARS};
use super::error::Sv203Error;
use super::types::{
    DriveCalibration, ServoAddress, ServoPosition, SpeedLevel, SteeringAngle, SteeringCalibration,
};

/// Most servos one scheduler drives (two boards of eight).
pub const MAX_SERVOS: usize = 16;

/// Settings of the output scheduler.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SchedulerConfig {
    /// The line it schedules for (baud rate and gap).
    pub line: Sv203Config,
    /// Share of the wire time the scheduler may fill, 0..=1; the rest is headroom
    /// for timing jitter of the loop (0.95).
    pub line_share: f64,
    /// Wire time left over after every changed target went out is used to send
    /// unchanged targets again once they are this old, s, so a line lost to noise
    /// is repaired without costing a busy loop anything (0 turns it off).
    pub refresh_s: f64,
}

impl Default for SchedulerConfig {
    fn default() -> Self {
        Self {
            line: Sv203Config::default(),
            line_share: 0.95,
            refresh_s: 1.0,
        }
    }
}

/// Running totals of the scheduler.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SchedulerStats {
    /// Steps taken.
    pub steps: u64,
    /// Servo moves put on lines.
    pub moves_sent: u64,
    /// Lines produced.
    pub lines: u64,
    /// Characters produced, CRs included.
    pub chars: u64,
    /// Targets replaced by a newer one before they went out.
    pub coalesced: u64,
    /// Unchanged targets sent again by the idle-time refresh.
    pub refreshed: u64,
    /// Wire time the produced lines take, gaps included, µs.
    pub wire_us: f64,
    /// Loop time the steps covered, µs.
    pub elapsed_us: f64,
}

/// What one step decided to send.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepReport {
    /// Lines to write now, in order.
    pub lines: Vec<Line, MAX_SERVOS>,
    /// Servo moves on those lines.
    pub moves: usize,
    /// Servos whose newest target is still waiting for wire time.
    pub pending: usize,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    address: ServoAddress,
    target: Option<ServoPosition>,
    sent: Option<ServoPosition>,
    /// Loop time of the last send, µs.
    sent_at_us: f64,
}

impl Slot {
    fn dirty(&self) -> bool {
        self.target.is_some() && self.target != self.sent
    }
}

/// Decides, each control cycle, which servo targets go over the line.
#[derive(Debug, Clone)]
pub struct OutputScheduler {
    config: SchedulerConfig,
    slots: Vec<Slot, MAX_SERVOS>,
    credit_us: f64,
    /// Slot the next step starts from, so every servo gets its turn.
    cursor: usize,
    stats: SchedulerStats,
}

impl OutputScheduler {
    /// A scheduler for these servos (sorted by board so lines restate boards rarely).
    pub fn new<E>(config: SchedulerConfig, servos: &[ServoAddress]) -> Result<Self, Sv203Error<E>> {
        let mut sorted: std::vec::Vec<ServoAddress> = servos.to_vec();
        sorted.sort();
        sorted.dedup();
        let mut slots = Vec::new();
        for address in sorted {
            slots
                .push(Slot {
                    address,
                    target: None,
                    sent: None,
                    sent_at_us: 0.0,
                })
                .map_err(|_| Sv203Error::UnknownServo(address))?;
        }
        Ok(Self {
            config,
            slots,
            credit_us: 0.0,
            cursor: 0,
            stats: SchedulerStats::default(),
        })
    }

    /// Running totals.
    pub fn stats(&self) -> SchedulerStats {
        self.stats
    }

    /// Wire time earned and not spent yet, µs.
    pub fn credit_us(&self) -> f64 {
        self.credit_us
    }

    /// Servos whose newest target has not gone out yet.
    pub fn pending(&self) -> usize {
        self.slots.iter().filter(|s| s.dirty()).count()
    }

    /// Wire time that one step of `dt_us` may fill, µs.
    pub fn budget_us(&self, dt_us: f64) -> f64 {
        dt_us * self.config.line_share.clamp(0.0, 1.0)
    }

    /// Sets the newest target of a servo; it goes out on a later step.
    pub fn set_target<E>(
        &mut self,
        address: ServoAddress,
        position: ServoPosition,
    ) -> Result<(), Sv203Error<E>> {
        let slot = self
            .slots
            .iter_mut()
            .find(|s| s.address == address)
            .ok_or(Sv203Error::UnknownServo(address))?;
        if slot.dirty() && slot.target != Some(position) {
            self.stats.coalesced += 1;
        }
        slot.target = Some(position);
        Ok(())
    }

    /// Sets a drive servo's target to a speed level, refusing levels above the
    /// line's safe limit unless `allow_unsafe_speed` is configured.
    pub fn set_speed<E>(
        &mut self,
        address: ServoAddress,
        level: SpeedLevel,
        calibration: &DriveCalibration,
    ) -> Result<(), Sv203Error<E>> {
        let level = self.config.line.check_speed(level)?;
        self.set_target(address, calibration.position(level))
    }

    /// Sets a steering servo's target to an angle; a NaN or infinite angle is
    /// refused and the servo keeps its previous target.
    pub fn set_steering<E>(
        &mut self,
        address: ServoAddress,
        angle: SteeringAngle,
        calibration: &SteeringCalibration,
    ) -> Result<(), Sv203Error<E>> {
        let position = calibration
            .try_position(angle)
            .ok_or(Sv203Error::NonFiniteAngle)?;
        self.set_target(address, position)
    }

    /// Forgets what the boards hold (after a write error or a reconnect), so every
    /// servo with a target is sent again.
    pub fn resend_all(&mut self) {
        for slot in &mut self.slots {
            slot.sent = None;
        }
    }

    /// One control cycle of `dt_us`: returns the lines to write now.
    pub fn step(&mut self, dt_us: f64) -> StepReport {
        let line_cfg = self.config.line;
        let earned = self.budget_us(dt_us.max(0.0));
        // Leftover credit carries over by at most one line, so an idle spell never
        // turns into a burst that would queue on the wire.
        let cap = earned + line_cfg.line_cost_us(MAX_LINE_CHARS);
        self.credit_us = (self.credit_us + earned).min(cap);
        self.stats.steps += 1;
        self.stats.elapsed_us += dt_us.max(0.0);

        let mut report = StepReport::default();
        let mut line = Line::new();
        let mut line_board = None;
        let mut on_line: Vec<usize, MAX_SERVOS> = Vec::new();
        let count = self.slots.len();
        let mut last_sent = None;
        for index in self.candidates() {
            let slot = self.slots[index];
            let Some(target) = slot.target else {
                continue;
            };
            let entry = entry_for(slot.address, target, line_board);
            if !entry_fits(&line, &entry) {
                self.commit(&mut line, &mut on_line, &mut report);
                line_board = None;
            }
            let entry = entry_for(slot.address, target, line_board);
            let cost_with = line_cfg.line_cost_us(line.wire_len() + entry_len(&entry));
            if cost_with > self.credit_us {
                break;
            }
            for command in entry.iter().flatten() {
                // `fits` was checked above, so the push cannot fail.
                let _ = line.push(*command);
            }
            line_board = Some(slot.address.board);
            let _ = on_line.push(index);
            if slot.dirty() {
                last_sent = Some(index);
            } else {
                self.stats.refreshed += 1;
            }
        }
        self.commit(&mut line, &mut on_line, &mut report);
        if let Some(index) = last_sent {
            self.cursor = (index + 1) % count.max(1);
        }
        report.pending = self.slots.iter().filter(|s| s.dirty()).count();
        if report.pending == 0 {
            // Nothing waits: unused credit is not banked beyond one line.
            self.credit_us = self.credit_us.min(line_cfg.line_cost_us(MAX_LINE_CHARS));
        }
        report
    }

    /// Slots to send, best first: changed targets in turn from the cursor, then
    /// unchanged ones due for a refresh, oldest first.
    fn candidates(&self) -> Vec<usize, MAX_SERVOS> {
        let count = self.slots.len();
        let mut out: Vec<usize, MAX_SERVOS> = (0..count)
            .map(|offset| (self.cursor + offset) % count)
            .filter(|&i| self.slots[i].dirty())
            .collect();
        let refresh_us = self.config.refresh_s * 1e6;
        if refresh_us > 0.0 {
            let now = self.stats.elapsed_us;
            let mut stale: Vec<usize, MAX_SERVOS> = (0..count)
                .filter(|&i| {
                    let s = &self.slots[i];
                    s.target.is_some() && !s.dirty() && now - s.sent_at_us >= refresh_us
                })
                .collect();
            stale.sort_unstable_by(|&a, &b| {
                self.slots[a]
                    .sent_at_us
                    .total_cmp(&self.slots[b].sent_at_us)
            });
            out.extend(stale);
        }
        out
    }

    fn commit(
        &mut self,
        line: &mut Line,
        on_line: &mut Vec<usize, MAX_SERVOS>,
        report: &mut StepReport,
    ) {
        if line.is_empty() {
            return;
        }
        let cost = self.config.line.line_cost_us(line.wire_len());
        self.credit_us -= cost;
        self.stats.lines += 1;
        self.stats.chars += line.wire_len() as u64;
        self.stats.wire_us += cost;
        self.stats.moves_sent += on_line.len() as u64;
        report.moves += on_line.len();
        let now = self.stats.elapsed_us;
        for &index in on_line.iter() {
            let slot = &mut self.slots[index];
            slot.sent = slot.target;
            slot.sent_at_us = now;
        }
        on_line.clear();
        let _ = report.lines.push(core::mem::take(line));
    }
}

/// The commands that move one servo on a line already addressing `line_board`.
fn entry_for(
    address: ServoAddress,
    target: ServoPosition,
    line_board: Option<super::types::BoardId>,
) -> [Option<Command>; 3] {
    let select = (line_board != Some(address.board)).then_some(Command::SelectBoard(address.board));
    [
        select,
        Some(Command::SelectServo(address.servo)),
        Some(Command::Move(target)),
    ]
}

fn entry_len(entry: &[Option<Command>; 3]) -> usize {
    entry.iter().flatten().map(Command::spelled_len).sum()
}

fn entry_fits(line: &Line, entry: &[Option<Command>; 3]) -> bool {
    line.wire_len() + entry_len(entry) <= MAX_LINE_CHARS
}

#[cfg(test)]
mod tests;
