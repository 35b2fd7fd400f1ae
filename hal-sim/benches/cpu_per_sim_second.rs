//! CPU the simulator uses per simulated second with every device streaming:
//! the 3DM-GX1 in continuous mode (0x31 at 115200, 100 Hz), a 10 Hz control loop
//! on the SV203 line (drive and steering lines), and a 20 Hz reader of all six
//! wheel counters on the port bus. Only the simulator's own threads are counted
//! (from /proc/self/task), not the host side this benchmark plays.
//!
//! Also measures the world step and a camera frame on their own.
//!
//! Run: `cargo bench -p hal-sim --bench cpu_per_sim_second` (optionally `-- SECONDS`).

use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::time::{Duration, Instant};

use hal_sim::{
    CameraSide, RoverWorld, ServoTargets, Simulator, StartOptions, World, render_camera,
};

/// Linux reports thread times in USER_HZ = 100 ticks per second.
const USER_HZ: f64 = 100.0;

/// CPU seconds used so far by the threads whose name starts with `hal-sim-`.
fn simulator_cpu_s() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    let mut ticks = 0u64;
    for t in tasks.flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !comm.starts_with("hal-sim-") {
            continue;
        }
        let stat = std::fs::read_to_string(t.path().join("stat")).unwrap_or_default();
        // Fields after the ")" that closes the name: state is field 3, utime 14, stime 15.
        let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
        let f: Vec<&str> = rest.split_whitespace().collect();
        ticks += f.get(11).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        ticks += f.get(12).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
    }
    ticks as f64 / USER_HZ
}

fn drain(port: &mut dyn serialport::SerialPort, buf: &mut [u8]) -> usize {
    let mut total = 0;
    while let Ok(n) = port.read(buf) {
        if n == 0 {
            break;
        }
        total += n;
        if n < buf.len() {
            break;
        }
    }
    total
}

fn streaming_benchmark(seconds: f64) -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::temp_dir().join(format!("hal-sim-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let sim = Simulator::start(StartOptions {
        dir: dir.clone(),
        world: World::default(),
        seed: 1,
    })?;
    let paths = sim.paths().clone();
    let mut gx1 = serialport::new(paths.gx1.to_string_lossy(), 38400)
        .timeout(Duration::from_millis(5))
        .open()?;
    gx1.write_all(&[0x29, 0x71, 0x00, 44, 0x00, 21, 0xAA])?;
    std::thread::sleep(Duration::from_millis(50));
    gx1.set_baud_rate(115_200)?;
    gx1.write_all(&[0x10, 0x00, 0x31])?;
    let mut sv = serialport::new(paths.sv203.to_string_lossy(), 9600)
        .timeout(Duration::from_millis(5))
        .open()?;
    let mut counter = UnixStream::connect(&paths.counter)?;
    // Latch every wheel at once (save), then read each hold register low, high.
    let mut read_wheels = vec![b'W', 0x03, 0x01, 0xBF, b'W', 0x03, 0x05, 0xA1];
    for c in 1..=6u16 {
        let (cmd, data) = if c <= 5 {
            (0x301u16, 0x300u16)
        } else {
            (0x305, 0x304)
        };
        let hold = if c <= 5 { 0x10 + c } else { 0x11 };
        for req in [
            [b'W', (cmd >> 8) as u8, cmd as u8, hold as u8],
            [b'R', (data >> 8) as u8, data as u8, 0],
            [b'R', (data >> 8) as u8, data as u8, 0],
        ] {
            read_wheels.extend_from_slice(&req);
        }
    }
    let mut buf = vec![0u8; 4096];
    let cpu0 = simulator_cpu_s();
    let t0 = Instant::now();
    let sim_t0 = sim.truth().t_s;
    let (mut imu_bytes, mut tick) = (0usize, 0u64);
    while t0.elapsed().as_secs_f64() < seconds {
        // 20 Hz: counters; 10 Hz: one drive line and one steering line.
        counter.write_all(&read_wheels)?;
        let mut resp = vec![0u8; read_wheels.len() / 2];
        counter.read_exact(&mut resp)?;
        if tick % 2 == 0 {
            let p = 150 + (tick / 2 % 5) as u8;
            sv.write_all(format!("BD1SV1M{p}SV4M{p}\r").as_bytes())?;
            // 18 characters take 18.75 ms at 9600 baud; the board then needs 3 ms.
            std::thread::sleep(Duration::from_millis(25));
            sv.write_all(format!("BD2SV1M{}SV3M{}\r", p - 10, p - 10).as_bytes())?;
        }
        let next = t0 + Duration::from_millis(50 * (tick + 1));
        while Instant::now() < next {
            imu_bytes += drain(gx1.as_mut(), &mut buf);
            std::thread::sleep(Duration::from_millis(2));
        }
        tick += 1;
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = simulator_cpu_s() - cpu0;
    let sim_s = sim.truth().t_s - sim_t0;
    let gx = sim.gx1_stats();
    let sv_stats = sim.sv203_stats();
    println!("streaming: {wall:.1} s wall, {sim_s:.1} s simulated");
    println!(
        "  IMU bytes received by the host: {imu_bytes} ({:.0} frames/s of 23 bytes)",
        imu_bytes as f64 / 23.0 / wall
    );
    println!(
        "  GX1 continuous frames sent: {}, SV203 lines accepted: {}, dropped too fast: {}",
        gx.continuous_frames, sv_stats.lines_accepted, sv_stats.dropped_too_fast
    );
    println!(
        "  simulator threads CPU: {cpu:.3} s = {:.2} % of one core = {:.4} CPU s per simulated s",
        100.0 * cpu / wall,
        cpu / sim_s
    );
    sim.stop();
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn world_step_benchmark() {
    let mut rover = RoverWorld::new(&World::default(), 1);
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(152);
    t.positions[1][..4].copy_from_slice(&[150, 106, 145, 111]);
    let steps = 2_000_000;
    let start = Instant::now();
    for _ in 0..steps {
        rover.step(0.005, &t);
    }
    let el = start.elapsed().as_secs_f64();
    println!(
        "world step: {:.0} ns per 5 ms step ({:.0}x real time at 200 Hz)",
        el / steps as f64 * 1e9,
        steps as f64 * 0.005 / el
    );
}

fn camera_benchmark() {
    let world = World::default();
    let truth = RoverWorld::new(&world, 1).truth();
    let n = 20;
    let start = Instant::now();
    for _ in 0..n {
        std::hint::black_box(render_camera(&world, &truth, CameraSide::Left, 1));
    }
    println!(
        "camera: {:.1} ms per 640x480 frame",
        start.elapsed().as_secs_f64() / f64::from(n) * 1e3
    );
}

fn main() {
    let seconds = std::env::args()
        .skip(1)
        .find_map(|a| a.parse::<f64>().ok())
        .unwrap_or(10.0);
    if let Err(e) = streaming_benchmark(seconds) {
        eprintln!("streaming benchmark failed: {e}");
        std::process::exit(1);
    }
    world_step_benchmark();
    camera_benchmark();
}
