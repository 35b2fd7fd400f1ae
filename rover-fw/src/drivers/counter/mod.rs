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

/// Six single-channel wheel encoders on an AM9513A board.
pub struct EncoderWheels<P> {
    board: Am9513<P>,
    config: EncoderConfig,
    last_raw: [u16; WHEELS],
    counts: [i64; WHEELS],
    /// Direction counts are taken in: the last commanded one that was not Stopped.
    sign: [i64; WHEELS],
}

impl<P> EncoderWheels<P> {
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
            let delta = i64::from(now.wrapping_sub(self.last_raw[i]));
            self.last_raw[i] = now;
            self.counts[i] += self.sign[i] * delta;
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
