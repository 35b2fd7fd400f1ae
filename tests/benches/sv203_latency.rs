//! SV203 at 9600 baud: ten servos retargeted every cycle by a control loop at 10,
//! 20 and 50 Hz through the rate-aware output scheduler, against hal-sim's boards.
//!
//! Prints, per loop rate, the command-to-actuation latency the emulator saw (from
//! the start of the cycle that set a target to the moment the board applied it),
//! how many targets were coalesced away, and the share of the line's physical
//! capacity the scheduler used. Run: `cargo bench -p tests --bench sv203_latency`.

use std::time::{Duration, Instant};

use hal_sim::{Simulator, StartOptions, World};
use rover_fw::drivers::serial::{SerialPort, StdDelay};
use rover_fw::drivers::sv203::{
    BoardId, OutputScheduler, SchedulerConfig, ServoAddress, ServoId, ServoPosition, Sv203,
    Sv203Config,
};

const RUN: Duration = Duration::from_secs(5);
const RATES_HZ: [u32; 3] = [10, 20, 50];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::temp_dir().join(format!("sv203-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let sim = Simulator::start(StartOptions {
        dir: dir.clone(),
        world: World::default(),
        seed: 3,
    })?;
    let line = Sv203Config::default();
    println!(
        "SV203 output scheduler, {} baud 8N1, {:.1} ms line gap, ten servos retargeted every cycle, {} s per rate",
        line.baud,
        f64::from(line.line_gap_us) / 1e3,
        RUN.as_secs()
    );
    println!("latency = loop asks for a target -> the emulated board applies it");
    println!(
        "  'sent' = of the targets that went out; 'any' = until that target or a newer one took effect"
    );
    println!(
        "{:>5} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10}",
        "loop",
        "achieved",
        "sent p50",
        "sent p99",
        "any p50",
        "any p99",
        "any max",
        "sent",
        "line chars",
        "with gaps"
    );
    let runs = RATES_HZ
        .iter()
        .map(|&hz| (hz, Output::Scheduled))
        .chain([(20, Output::EveryServo)]);
    for (hz, output) in runs {
        if output == Output::EveryServo {
            println!(
                "without the scheduler: every servo every cycle, each line waiting for the wire"
            );
        }
        let port = SerialPort::open(&sim.paths().sv203, line.baud)?;
        let mut boards = Sv203::new(port, StdDelay, line);
        let r = run_rate(&sim, &mut boards, hz, output)?;
        let elapsed_us = r.elapsed.as_secs_f64() * 1e6;
        let stats = boards.stats();
        let char_share = stats.chars as f64 * line.char_time_us() / elapsed_us;
        let gap_share = (stats.chars as f64 * line.char_time_us()
            + stats.lines as f64 * f64::from(line.line_gap_us))
            / elapsed_us;
        println!(
            "{:>3}Hz {:>7.1}Hz {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8.1}% {:>9.1}% {:>9.1}%",
            hz,
            r.cycles as f64 / r.elapsed.as_secs_f64(),
            percentile(&r.own_ms, 0.50),
            percentile(&r.own_ms, 0.99),
            percentile(&r.newest_wins_ms, 0.50),
            percentile(&r.newest_wins_ms, 0.99),
            percentile(&r.newest_wins_ms, 1.0),
            100.0 * r.own_ms.len() as f64 / r.requested as f64,
            100.0 * char_share,
            100.0 * gap_share,
        );
        println!(
            "       {} cycles, {} targets coalesced, {} lines, {} chars",
            r.cycles, r.coalesced, stats.lines, stats.chars
        );
    }
    let stats = sim.sv203_stats();
    println!(
        "emulator: {} lines accepted, {} dropped for a short gap, {} dropped as too long",
        stats.lines_accepted, stats.dropped_too_fast, stats.dropped_too_long
    );
    sim.stop();
    let _ = std::fs::remove_dir_all(&dir);
    step_cost()
}

/// CPU cost of one scheduler step (ten new targets and the packing), in memory.
fn step_cost() -> Result<(), Box<dyn std::error::Error>> {
    const STEPS: u64 = 100_000;
    let servos = servos();
    let mut scheduler = OutputScheduler::new::<()>(SchedulerConfig::default(), &servos)
        .map_err(|e| format!("{e:?}"))?;
    let start = Instant::now();
    let mut lines = 0;
    for cycle in 0..STEPS {
        for (i, &address) in servos.iter().enumerate() {
            let p = ServoPosition(target(cycle, i));
            scheduler
                .set_target::<()>(address, p)
                .map_err(|e| format!("{e:?}"))?;
        }
        lines += scheduler.step(20_000.0).lines.len();
    }
    let per_step_us = start.elapsed().as_secs_f64() * 1e6 / STEPS as f64;
    println!(
        "scheduler step (10 targets + packing), in memory: {per_step_us:.2} us per step ({lines} lines planned)"
    );
    Ok(())
}

struct RateResult {
    cycles: u64,
    elapsed: Duration,
    requested: u64,
    coalesced: u64,
    /// Request to actuation of the targets that went out.
    own_ms: Vec<f64>,
    /// Request to actuation of that target or a newer one, for every request.
    newest_wins_ms: Vec<f64>,
}

fn servos() -> Vec<ServoAddress> {
    let at = |board, n| ServoAddress {
        board: BoardId(board),
        servo: ServoId::new(n).expect("servo 1-8"),
    };
    (1..=6)
        .map(|n| at(1, n))
        .chain((1..=4).map(|n| at(2, n)))
        .collect()
}

/// A new target every cycle for every servo, unique per servo over 170 cycles.
fn target(cycle: u64, index: usize) -> u8 {
    40 + ((cycle + index as u64 * 17) % 170) as u8
}

/// How a cycle's targets reach the line.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Output {
    /// Through the rate-aware scheduler.
    Scheduled,
    /// Every servo every cycle, packed, each line waiting for the wire: the
    /// straightforward loop the scheduler replaces.
    EveryServo,
}

fn run_rate(
    sim: &Simulator,
    boards: &mut Sv203<SerialPort, StdDelay>,
    hz: u32,
    output: Output,
) -> Result<RateResult, Box<dyn std::error::Error>> {
    let servos = servos();
    let mut scheduler = OutputScheduler::new::<()>(SchedulerConfig::default(), &servos)
        .map_err(|e| format!("{e:?}"))?;
    let period = Duration::from_secs_f64(1.0 / f64::from(hz));
    // When each cycle asked for its targets.
    let mut asked: Vec<Instant> = Vec::new();
    let events_before = sim.servo_events().len();
    let start = Instant::now();
    let mut last = start;
    while start.elapsed() < RUN {
        let now = Instant::now();
        let cycle = asked.len() as u64;
        for (i, &address) in servos.iter().enumerate() {
            let p = ServoPosition(target(cycle, i));
            if output == Output::Scheduled {
                scheduler
                    .set_target::<()>(address, p)
                    .map_err(|e| format!("{e:?}"))?;
            }
        }
        asked.push(now);
        // The loop's real period, so a late cycle earns the wire time it really had.
        let dt = now.duration_since(last).max(period);
        last = now;
        if output == Output::Scheduled {
            for line in scheduler.step(dt.as_secs_f64() * 1e6).lines {
                boards.send_line(&line)?;
            }
        } else {
            let moves: Vec<_> = servos
                .iter()
                .enumerate()
                .map(|(i, &a)| (a, ServoPosition(target(cycle, i))))
                .collect();
            boards.move_servos(&moves)?;
        }
        let next = start + period * u32::try_from(asked.len())?;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    let elapsed = start.elapsed();
    std::thread::sleep(Duration::from_millis(300));
    let events = sim.servo_events();
    let mut own_ms = Vec::new();
    let mut newest_wins_ms = Vec::new();
    for (i, address) in servos.iter().enumerate() {
        // (time, cycle whose target it carried) of every move of this servo.
        let moves: Vec<(Instant, usize)> = events[events_before..]
            .iter()
            .filter(|e| e.board == address.board.0 && e.servo == address.servo.get())
            .filter_map(|e| cycle_of(e.position, i, e.at, &asked).map(|c| (e.at, c)))
            .collect();
        for &(at, c) in &moves {
            own_ms.push(ms(at.saturating_duration_since(asked[c])));
        }
        // Each request counts as actuated when it or a newer one of the same servo
        // takes effect: the delay the control loop actually sees.
        for (c, &when) in asked.iter().enumerate() {
            if let Some(&(at, _)) = moves.iter().find(|&&(_, carried)| carried >= c) {
                newest_wins_ms.push(ms(at.saturating_duration_since(when)));
            }
        }
    }
    own_ms.sort_by(f64::total_cmp);
    newest_wins_ms.sort_by(f64::total_cmp);
    Ok(RateResult {
        cycles: asked.len() as u64,
        elapsed,
        requested: asked.len() as u64 * servos.len() as u64,
        coalesced: scheduler.stats().coalesced,
        own_ms,
        newest_wins_ms,
    })
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// The latest cycle at or before `at` whose target for servo `index` was `position`.
fn cycle_of(position: u8, index: usize, at: Instant, asked: &[Instant]) -> Option<usize> {
    (0..asked.len())
        .rev()
        .find(|&c| asked[c] <= at && target(c as u64, index) == position)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[index.min(sorted.len() - 1)]
}
