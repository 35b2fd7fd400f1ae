//! Wheel odometry: the [`WheelCounter`] interface and its implementation on the
//! AM9513A board with single-channel encoders (devices.md §3).
//!
//! The AM9513 only counts up, so [`EncoderWheels`] takes the sign of motion from
//! the commanded drive direction; a quadrature board (signed counts, direction from
//! the encoder) implements the same trait and ignores [`WheelCounter::set_direction`].

mod am9513;
mod port_io;

pub use am9513::{Am9513, Am9513Config, CounterError, CounterId, DEFAULT_BASE, encoder_mode, op};
pub use port_io::{
    DEV_PORT, DevPort, PortBusSocket, PortError, PortIo, SOCKET_OP_READ, SOCKET_OP_WRITE,
    SOCKET_STATUS_NOT_DECODED, SOCKET_STATUS_OK, SOCKET_STATUS_UNKNOWN_OP,
};

/// The rover's six wheels, in the servo map's order (devices.md §1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Wheel {
    /// Front left.
    FrontLeft,
    /// Middle left.
    MiddleLeft,
    /// Rear left.
    RearLeft,
    /// Front right.
    FrontRight,
    /// Middle right.
    MiddleRight,
    /// Rear right.
    RearRight,
}

/// Number of wheels.
pub const WHEELS: usize = 6;

impl Wheel {
    /// Every wheel, in index order.
    pub const ALL: [Wheel; WHEELS] = [
        Wheel::FrontLeft,
        Wheel::MiddleLeft,
        Wheel::RearLeft,
        Wheel::FrontRight,
        Wheel::MiddleRight,
        Wheel::RearRight,
    ];

    /// Position in [`Wheel::ALL`] and in per-wheel arrays.
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Which way a wheel is being driven.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Direction {
    /// Forward.
    #[default]
    Forward,
    /// Backward.
    Reverse,
    /// Commanded to stop; counts still arriving are coasting in the last direction.
    Stopped,
}

/// Cumulative travel of every wheel since the counters were set up.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelTravel {
    /// Signed travel per wheel, metres.
    pub metres: [f64; WHEELS],
    /// Signed counts per wheel.
    pub counts: [i64; WHEELS],
}

/// Per-wheel odometry, whatever the counting hardware.
pub trait WheelCounter {
    /// What a failed sample reports.
    type Error;

    /// Samples every wheel at once; returns the cumulative signed travel.
    fn sample(&mut self) -> Result<WheelTravel, Self::Error>;

    /// Tells the counter which way a wheel is being driven. Single-channel
    /// encoders need it for the sign; quadrature counters ignore it.
    fn set_direction(&mut self, wheel: Wheel, direction: Direction) {
        let _ = (wheel, direction);
    }
}

/// Encoder and wheel geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderConfig {
    /// Counter wired to each wheel, in [`Wheel::ALL`] order.
    pub counters: [CounterId; WHEELS],
    /// Travel per count, m (thesis §5.2.2: 1.866 mm).
    pub metres_per_count: f64,
}

/// Largest count difference one sample accepts by default (1000 counts, 1.87 m).
///
/// Derived from the top wheel speed and the read interval: level 10 is a rim
/// speed of 0.2 m/s (devices.md §1), 107 counts/s at 1.866 mm per count, so the
/// 10 Hz loop sees about 11 counts a sample; 1000 counts leave room for a loop
/// that stalls for 9 s at top speed. A board that was reset or re-powered reads
/// near zero again, and the difference modulo 2^16 from the last raw value is
/// then up to 65535 counts (122 m): larger than this bound in 98.5% of cases.
pub const DEFAULT_MAX_COUNTS_PER_SAMPLE: u16 = 1000;

/// Counters of what [`EncoderWheels`] refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EncoderStats {
    /// Per-wheel differences larger than the plausible maximum, dropped (the
    /// board was most likely reset); the wheel re-synced to the new raw count.
    pub implausible_jumps: u64,
}

/// Six single-channel wheel encoders on an AM9513A board.
pub struct EncoderWheels<P> {
    board: Am9513<P>,
    config: EncoderConfig,
    max_counts_per_sample: u16,
    last_raw: [u16; WHEELS],
    counts: [i64; WHEELS],
    /// Direction counts are taken in: the last commanded one that was not Stopped.
    sign: [i64; WHEELS],
    stats: EncoderStats,
}

impl<P> EncoderWheels<P> {
    /// Sets the largest count difference one sample accepts per wheel
    /// ([`DEFAULT_MAX_COUNTS_PER_SAMPLE`] unless set); a larger one is dropped and
    /// counted in [`EncoderStats::implausible_jumps`]. Raise it for a slower read
    /// interval or a faster rover; `u16::MAX` accepts every difference.
    pub fn with_max_counts_per_sample(mut self, counts: u16) -> Self {
        self.max_counts_per_sample = counts;
        self
    }

    /// The largest count difference one sample accepts per wheel.
    pub fn max_counts_per_sample(&self) -> u16 {
        self.max_counts_per_sample
    }

    /// What the wheels refused so far.
    pub fn stats(&self) -> EncoderStats {
        self.stats
    }

    /// Gives the board back.
    pub fn release(self) -> Am9513<P> {
        self.board
    }

    /// The board, for raw access (status, digital I/O).
    pub fn board_mut(&mut self) -> &mut Am9513<P> {
        &mut self.board
    }
}

impl<P: PortIo> EncoderWheels<P> {
    /// Resets the board, sets every wheel's counter up from zero and arms them.
    pub fn new(
        mut board: Am9513<P>,
        config: EncoderConfig,
    ) -> Result<Self, CounterError<P::Error>> {
        board.setup_encoders(&config.counters)?;
        Ok(Self {
            board,
            config,
            last_raw: [0; WHEELS],
            counts: [0; WHEELS],
            sign: [1; WHEELS],
            max_counts_per_sample: DEFAULT_MAX_COUNTS_PER_SAMPLE,
            stats: EncoderStats::default(),
        })
    }

    /// Adopts counters that are already running (after a restart of the process
    /// or a reconnect), without resetting them: travel restarts at zero here.
    pub fn resume(
        mut board: Am9513<P>,
        config: EncoderConfig,
    ) -> Result<Self, CounterError<P::Error>> {
        let mut raw = [0u16; WHEELS];
        board.sample(&config.counters, &mut raw)?;
        Ok(Self {
            board,
            config,
            last_raw: raw,
            counts: [0; WHEELS],
            sign: [1; WHEELS],
            max_counts_per_sample: DEFAULT_MAX_COUNTS_PER_SAMPLE,
            stats: EncoderStats::default(),
        })
    }
}

impl<P: PortIo> WheelCounter for EncoderWheels<P> {
    type Error = CounterError<P::Error>;

    fn sample(&mut self) -> Result<WheelTravel, Self::Error> {
        let mut raw = [0u16; WHEELS];
        self.board.sample(&self.config.counters, &mut raw)?;
        let mut travel = WheelTravel::default();
        for (i, &now) in raw.iter().enumerate() {
            // Counts only go up and wrap at 2^16 (~122 m of wheel travel); the
            // difference modulo 2^16 is right as long as we sample more often.
            let delta = now.wrapping_sub(self.last_raw[i]);
            self.last_raw[i] = now;
            if delta > self.max_counts_per_sample {
                // No wheel gets that far between two reads: the board restarted
                // (reset, re-powered) and counts from zero again. Adding the wrapped
                // difference would invent up to 122 m of travel.
                self.stats.implausible_jumps += 1;
                tracing::warn!(
                    wheel = ?Wheel::ALL[i],
                    counts = delta,
                    limit = self.max_counts_per_sample,
                    "counter board: wheel count jumped by more than a wheel can travel between reads (board reset?); dropped and re-synced"
                );
            } else {
                self.counts[i] += self.sign[i] * i64::from(delta);
            }
            travel.counts[i] = self.counts[i];
            travel.metres[i] = self.counts[i] as f64 * self.config.metres_per_count;
        }
        Ok(travel)
    }

    fn set_direction(&mut self, wheel: Wheel, direction: Direction) {
        match direction {
            Direction::Forward => self.sign[wheel.index()] = 1,
            Direction::Reverse => self.sign[wheel.index()] = -1,
            Direction::Stopped => {}
        }
    }
}

#[cfg(test)]
mod tests;
