//! 3DM-GX1 continuous 0x31 at 115200 baud against hal-sim's unit: frames per
//! second delivered and lost, and CPU time of the reading thread per frame.
//! Run: `cargo bench -p tests --bench gx1_stream`.

use std::time::{Duration, Instant};

use hal_sim::{Simulator, StartOptions, World};
use rover_fw::drivers::gx1::{
    EulerAccelRate, FACTORY_BAUD, FrameReader, GainScales, Gx1, Gx1Config, TickClock, checksum, cmd,
};
use rover_fw::drivers::serial::{SerialPort, StdDelay};

const RUN: Duration = Duration::from_secs(10);

/// CPU time this thread has run, from the scheduler's own account (ns).
fn thread_cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::temp_dir().join(format!("gx1-stream-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let sim = Simulator::start(StartOptions {
        dir: dir.clone(),
        world: World::default(),
        seed: 5,
    })?;
    let port = SerialPort::open(&sim.paths().gx1, FACTORY_BAUD)?;
    let mut imu = Gx1::new(port, StdDelay, Gx1Config::default());
    imu.switch_to_115200()?;
    imu.read_gains()?;
    imu.start_continuous(cmd::EULER_ACCEL_RATE)?;
    imu.next_euler_accel_rate()?;

    let sent_before = sim.gx1_stats().continuous_frames;
    let counted_before = imu.stream_stats();
    let cpu_before = thread_cpu_ns();
    let start = Instant::now();
    let mut delivered = 0u64;
    let mut yaw_sum = 0.0;
    while start.elapsed() < RUN {
        let r = imu.next_euler_accel_rate()?;
        yaw_sum += r.euler.yaw;
        delivered += 1;
    }
    let elapsed = start.elapsed().as_secs_f64();
    let cpu_after = thread_cpu_ns();
    let sent = sim.gx1_stats().continuous_frames - sent_before;
    let counted = imu.stream_stats();
    imu.stop_continuous()?;

    println!("3DM-GX1 continuous 0x31 (23-byte frames) at 115200 baud, {elapsed:.1} s");
    println!(
        "frames sent by the unit:   {sent} ({:.1}/s)",
        sent as f64 / elapsed
    );
    println!(
        "frames delivered:          {delivered} ({:.1}/s)",
        delivered as f64 / elapsed
    );
    println!(
        "frames not delivered:      {}",
        sent.saturating_sub(delivered)
    );
    println!(
        "bad checksums / lost bytes: {} / {}",
        counted.bad_checksums - counted_before.bad_checksums,
        counted.lost_bytes - counted_before.lost_bytes
    );
    match (cpu_before, cpu_after) {
        (Some(a), Some(b)) if delivered > 0 => {
            let per_frame_us = (b - a) as f64 / 1e3 / delivered as f64;
            println!(
                "reader thread CPU:         {:.1} us per frame ({:.2}% of one core)",
                per_frame_us,
                (b - a) as f64 / 1e7 / elapsed
            );
        }
        _ => println!("reader thread CPU:         unavailable (no /proc/thread-self/schedstat)"),
    }
    println!(
        "(mean yaw {:.3} rad, so the decode is not optimised away)",
        yaw_sum / delivered.max(1) as f64
    );
    sim.stop();
    let _ = std::fs::remove_dir_all(&dir);
    decode_only();
    Ok(())
}

/// The resynchronising reader and the SI decode alone, on frames in memory with
/// one corrupted byte in every hundred frames: the cost without the serial port.
fn decode_only() {
    const FRAMES: usize = 200_000;
    let mut bytes = Vec::with_capacity(FRAMES * 23);
    for i in 0..FRAMES {
        let mut f = vec![cmd::EULER_ACCEL_RATE];
        for w in 0..10u16 {
            f.extend_from_slice(&((i as u16).wrapping_mul(7).wrapping_add(w * 977)).to_be_bytes());
        }
        let sum = checksum(&f);
        f.extend_from_slice(&sum.to_be_bytes());
        if i % 100 == 50 {
            f[7] ^= 0x10;
        }
        bytes.extend(f);
    }
    let mut reader =
        FrameReader::new(cmd::EULER_ACCEL_RATE).unwrap_or_else(|| unreachable!("0x31 has a reply"));
    let gains = GainScales::default();
    let mut clock = TickClock::new(0.006_553_6);
    let start = Instant::now();
    let mut sum = 0.0;
    for &b in &bytes {
        if let Some(frame) = reader.push(b) {
            sum += EulerAccelRate::decode(&frame, &gains, &mut clock).euler.yaw;
        }
    }
    let ns = start.elapsed().as_secs_f64() * 1e9;
    let stats = reader.stats();
    println!(
        "decode only (in memory):   {:.0} ns per frame, {} frames, {} bad checksums (checksum {sum:.1})",
        ns / stats.frames.max(1) as f64,
        stats.frames,
        stats.bad_checksums
    );
}
