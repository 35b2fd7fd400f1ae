//! The servo changes a running simulator keeps for tests: a ring buffer of bounded
//! size, so a long run does not grow without limit, with a cursor for readers that
//! want only what is new.

use std::collections::VecDeque;

use crate::devices::sv203::ServoChange;

/// Servo changes the simulator keeps; older ones are dropped (and counted). At the
/// SV203 line's limit, ~75 lines per second of up to six changes, this is over three
/// minutes of continuous driving.
pub const SERVO_EVENT_CAPACITY: usize = 100_000;

/// The last [`SERVO_EVENT_CAPACITY`] servo changes, numbered from 0 since start.
#[derive(Debug, Clone)]
pub(crate) struct ServoLog {
    changes: VecDeque<ServoChange>,
    capacity: usize,
    /// Changes dropped from the front: the number of the oldest one kept.
    dropped: u64,
}

impl ServoLog {
    pub fn new(capacity: usize) -> Self {
        Self {
            changes: VecDeque::new(),
            capacity: capacity.max(1),
            dropped: 0,
        }
    }

    /// Appends changes, dropping the oldest beyond the capacity.
    pub fn extend(&mut self, changes: &[ServoChange]) {
        for &c in changes {
            if self.changes.len() == self.capacity {
                self.changes.pop_front();
                self.dropped += 1;
            }
            self.changes.push_back(c);
        }
    }

    /// Changes dropped so far to keep within the capacity.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Number the next change will get: every change recorded so far.
    pub fn end(&self) -> u64 {
        self.dropped + self.changes.len() as u64
    }

    /// The kept changes numbered `since` or later, oldest first.
    pub fn since(&self, since: u64) -> impl Iterator<Item = &ServoChange> {
        let skip = since.saturating_sub(self.dropped);
        self.changes
            .iter()
            .skip(usize::try_from(skip).unwrap_or(usize::MAX))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn change(i: u64) -> ServoChange {
        ServoChange {
            at: Duration::from_millis(i),
            board: 1,
            servo: 1,
            position: (i % 256) as u8,
        }
    }

    fn times(log: &ServoLog, since: u64) -> Vec<u64> {
        log.since(since).map(|c| c.at.as_millis() as u64).collect()
    }

    #[test]
    fn the_log_keeps_the_newest_changes_and_counts_the_dropped_ones() {
        let mut log = ServoLog::new(3);
        log.extend(&(0..5).map(change).collect::<Vec<_>>());
        assert_eq!(times(&log, 0), [2, 3, 4]);
        assert_eq!((log.dropped(), log.end()), (2, 5));
    }

    #[test]
    fn a_cursor_reads_only_what_is_new() {
        let mut log = ServoLog::new(10);
        log.extend(&[change(0), change(1)]);
        let cursor = log.end();
        assert_eq!(times(&log, cursor), Vec::<u64>::new());
        log.extend(&[change(2)]);
        assert_eq!(times(&log, cursor), [2]);
        // A cursor from before what was dropped starts at the oldest kept.
        let mut small = ServoLog::new(2);
        small.extend(&(0..4).map(change).collect::<Vec<_>>());
        assert_eq!(times(&small, 1), [2, 3]);
        assert_eq!(times(&small, 3), [3]);
    }
}
