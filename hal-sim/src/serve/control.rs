//! The control socket: ground truth, statistics, faults, plug state and camera
//! frames, one text line per request and one JSON line per response (`CONTROL.md`).

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use serde_json::{Value, json};

use crate::serve::simulator::{Shared, is_retry, spawn_guarded};
use crate::world::camera::{CameraSide, render_camera};
use crate::world::faults::{Device, Faults};

/// Longest request line accepted, bytes with its newline; a longer one gets an
/// error and the connection is closed.
const MAX_LINE: usize = 4096;

/// Answers one request line.
pub(crate) fn answer(shared: &Shared, line: &str) -> Value {
    let mut words = line.split_whitespace();
    let cmd = words.next().unwrap_or("");
    let args: Vec<&str> = words.collect();
    match (cmd, args.as_slice()) {
        ("truth", []) => serde_json::to_value(shared.lock().world.truth())
            .unwrap_or_else(|e| error(&e.to_string())),
        ("stats", []) => {
            let core = shared.lock();
            json!({ "sv203": core.sv203.stats(), "gx1": core.gx1.stats(), "counter": core.counter_stats })
        }
        ("servos", []) => {
            let core = shared.lock();
            json!({ "boards": core.cfg.sv203.board_ids, "positions": core.sv203.positions() })
        }
        ("fault", [device, rest @ ..]) => match (Device::from_name(device), parse_faults(rest)) {
            (Some(d), Ok(f)) => {
                shared.lock().faults[d as usize] = f;
                json!({ "ok": true, "device": d.name(), "faults": f })
            }
            (None, _) => error(&format!(
                "unknown device `{device}`: use sv203, gx1 or counter"
            )),
            (_, Err(e)) => error(&e),
        },
        ("unplug" | "replug", [device]) => match Device::from_name(device) {
            Some(d) => {
                shared.plugged[d as usize].store(cmd == "replug", Ordering::Relaxed);
                json!({ "ok": true, "device": d.name(), "plugged": cmd == "replug" })
            }
            None => error(&format!(
                "unknown device `{device}`: use sv203, gx1 or counter"
            )),
        },
        ("camera", [side, path]) => camera(shared, side, Path::new(path)),
        _ => error(&format!(
            "unknown request `{}`: use truth, stats, servos, fault DEVICE corrupt=R drop=R silent=0|1, unplug DEVICE, replug DEVICE, camera left|right PATH",
            line.trim()
        )),
    }
}

fn error(msg: &str) -> Value {
    json!({ "error": msg })
}

fn camera(shared: &Shared, side: &str, path: &Path) -> Value {
    let side = match side {
        "left" => CameraSide::Left,
        "right" => CameraSide::Right,
        other => return error(&format!("unknown camera `{other}`: use left or right")),
    };
    let (truth, cfg, seed) = {
        let core = shared.lock();
        (core.world.truth(), core.cfg.clone(), core.seed)
    };
    // Render outside the lock: the devices keep their timing meanwhile.
    let image = render_camera(&cfg, &truth, side, seed);
    match image.write_ppm(path) {
        Ok(()) => {
            json!({ "path": path.display().to_string(), "width": image.width, "height": image.height, "t_s": truth.t_s })
        }
        Err(e) => error(&format!("cannot write {}: {e}", path.display())),
    }
}

/// Parses `corrupt=R drop=R silent=0|1`; missing keys are 0.
fn parse_faults(args: &[&str]) -> Result<Faults, String> {
    let mut f = Faults::default();
    for a in args {
        let (k, v) = a
            .split_once('=')
            .ok_or_else(|| format!("`{a}` is not key=value"))?;
        match k {
            "corrupt" => {
                f.corrupt_rate = v
                    .parse()
                    .map_err(|_| format!("corrupt={v} is not a number"))?
            }
            "drop" => f.drop_rate = v.parse().map_err(|_| format!("drop={v} is not a number"))?,
            "silent" => {
                f.silent = match v {
                    "0" => false,
                    "1" => true,
                    _ => return Err(format!("silent={v}: use 0 or 1")),
                }
            }
            _ => {
                return Err(format!(
                    "unknown fault key `{k}`: use corrupt, drop, silent"
                ));
            }
        }
    }
    f.validate()?;
    Ok(f)
}

fn serve_client(shared: Arc<Shared>, stream: UnixStream) {
    if stream
        .set_read_timeout(Some(Duration::from_millis(100)))
        .is_err()
    {
        return;
    }
    let Ok(mut writer) = stream.try_clone() else {
        return;
    };
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    while !shared.stop.load(Ordering::Relaxed) {
        // Read at most one byte past the limit, so a client that never sends a
        // newline cannot make the line grow without bound.
        let room = (MAX_LINE + 1).saturating_sub(line.len()) as u64;
        match (&mut reader).take(room).read_line(&mut line) {
            Ok(0) => return,
            Ok(_) if line.len() > MAX_LINE => {
                let reply = error(&format!(
                    "request line longer than {MAX_LINE} bytes: closing the connection"
                ));
                let _ = writeln!(writer, "{reply}");
                return;
            }
            Ok(_) if !line.ends_with('\n') => continue,
            Ok(_) => {
                let reply = answer(&shared, &line);
                line.clear();
                if writeln!(writer, "{reply}").is_err() {
                    return;
                }
            }
            Err(e) if is_retry(&e) => {
                continue;
            }
            Err(_) => return,
        }
    }
}

/// Accepts control clients until the simulator stops.
pub(crate) fn serve_control(shared: Arc<Shared>, listener: UnixListener, _path: PathBuf) {
    let mut clients = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let s = shared.clone();
                if let Ok(h) = spawn_guarded(&shared, "ctl-cli", move || serve_client(s, stream)) {
                    clients.push(h);
                }
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
        clients.retain(|h: &std::thread::JoinHandle<()>| !h.is_finished());
    }
    for h in clients {
        let _ = h.join();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_arguments_parse_and_bad_ones_name_the_key() {
        let f = parse_faults(&["corrupt=0.1", "drop=0.2", "silent=1"]).expect("valid");
        assert_eq!(
            f,
            Faults {
                corrupt_rate: 0.1,
                drop_rate: 0.2,
                silent: true
            }
        );
        assert!(parse_faults(&["drop=2"]).unwrap_err().contains("drop_rate"));
        assert!(parse_faults(&["loud=1"]).unwrap_err().contains("loud"));
    }
}
