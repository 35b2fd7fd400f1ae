//! What the driver tests share: a simulator in its own directory, a noise-free
//! world, and the rover-fw drivers opened on the simulator's devices.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use hal_sim::{Simulator, StartOptions, World};
use rover_fw::drivers::counter::{Am9513, Am9513Config, PortBusSocket};
use rover_fw::drivers::gx1::{FACTORY_BAUD, Gx1, Gx1Config};
use rover_fw::drivers::serial::{SerialPort, StdDelay};
use rover_fw::drivers::sv203::{BoardId, ServoAddress, ServoId, Sv203, Sv203Config};

/// The SV203 driver on a Linux serial port.
pub type Servos = Sv203<SerialPort, StdDelay>;
/// The 3DM-GX1 driver on a Linux serial port.
pub type Imu = Gx1<SerialPort, StdDelay>;

/// A running simulator and the directory it serves its devices from.
pub struct Rig {
    /// The simulator.
    pub sim: Simulator,
    /// Its device directory.
    pub dir: PathBuf,
}

impl Drop for Rig {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A world whose sensors have no noise or bias, so readings can be compared
/// with the truth at the resolution of the wire format.
pub fn quiet_world() -> World {
    let mut world = World::default();
    world.imu.gyro_noise_rad_s = 0.0;
    world.imu.gyro_bias_rad_s = [0.0; 3];
    world.imu.accel_noise_g = 0.0;
    world.imu.mag_noise_gauss = 0.0;
    world.imu.yaw_noise_deg = 0.0;
    world
}

/// Starts a simulator of `world` in a fresh directory named after the test.
pub fn start(name: &str, world: World) -> Rig {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("drivers-it-{}-{n}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("test directory can be created");
    let sim = Simulator::start(StartOptions {
        dir: dir.clone(),
        world,
        seed: 11,
    })
    .expect("simulator starts");
    Rig { sim, dir }
}

impl Rig {
    /// The servo boards' driver at 9600 baud. The emulator stamps bytes when it
    /// reads them from the pty, so on a loaded test machine a line can look early:
    /// the tests keep a 5 ms gap instead of the default 3.5 ms.
    pub fn servos(&self) -> Servos {
        let port = SerialPort::open(&self.sim.paths().sv203, 9600).expect("sv203 pty opens");
        let config = Sv203Config {
            line_gap_us: 5_000,
            ..Sv203Config::default()
        };
        Sv203::new(port, StdDelay, config)
    }

    /// The IMU driver at the unit's factory rate.
    pub fn imu(&self) -> Imu {
        let port = SerialPort::open(&self.sim.paths().gx1, FACTORY_BAUD).expect("gx1 pty opens");
        Gx1::new(port, StdDelay, Gx1Config::default())
    }

    /// The IMU driver after switching the unit to 115200 and reading its gains.
    pub fn fast_imu(&self) -> Imu {
        let mut imu = self.imu();
        imu.switch_to_115200().expect("unit switches to 115200");
        imu.read_gains().expect("gains read at 115200");
        imu
    }

    /// The counter board on the simulator's port-bus socket.
    pub fn counter_board(&self) -> Am9513<PortBusSocket> {
        let bus = PortBusSocket::connect(&self.sim.paths().counter, Duration::from_millis(500))
            .expect("port bus connects");
        Am9513::new(bus, Am9513Config::default())
    }
}

/// `board`/`servo` as a driver address.
pub fn servo(board: u8, servo: u8) -> ServoAddress {
    ServoAddress {
        board: BoardId(board),
        servo: ServoId::new(servo).expect("servo 1-8"),
    }
}

/// Retries `f` until it succeeds or `within` passes; returns the last result.
pub fn eventually<T, E>(within: Duration, mut f: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    let deadline = Instant::now() + within;
    loop {
        let result = f();
        if result.is_ok() || Instant::now() >= deadline {
            return result;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
