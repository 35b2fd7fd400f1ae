//! The mission as Foxglove's 3D panel draws it: agent poses and paths as
//! `foxglove.PosesInFrame`, tasks and agents as `foxglove.SceneUpdate` entities, in
//! one fixed frame `mission` (x east, y north, metres, as the scenario states
//! positions). The schemas are written here after Foxglove's published JSON schemas
//! (same titles, field names and types), for the parts these messages use.
//!
//! Topics:
//! - `/foxglove/path/<agent>`: the path the agent actually drove (bounded like the UI's
//!   trail), its last pose the latest report with its heading;
//! - `/foxglove/plan/<agent>`: the planned traverse, from where it is through the
//!   goals of its step under way and the steps to come;
//! - `/foxglove/scene`: a cube per task coloured by its state, an arrow and a label per
//!   agent.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde_json::{Value, json};
use tokio::sync::watch;

use super::{LogSchema, MissionLog};
use crate::executive::Snapshot;
use crate::executive::state::{StepKind, TaskStatus};
use crate::planner::scenario::Scenario;
use crate::ui::history::{TRAIL_POINTS, TRAIL_STEP_M, Trail};

/// The one frame every message is in.
pub const FRAME: &str = "mission";
/// Shortest wall time between two writes of the poses and the scene.
pub const PERIOD: Duration = Duration::from_millis(500);

/// `foxglove.PosesInFrame`.
pub static POSES_IN_FRAME: LogSchema = LogSchema {
    name: "foxglove.PosesInFrame",
    build: poses_in_frame_schema,
};
/// `foxglove.SceneUpdate`.
pub static SCENE_UPDATE: LogSchema = LogSchema {
    name: "foxglove.SceneUpdate",
    build: scene_update_schema,
};

fn object(title: &str, description: &str, properties: Value) -> Value {
    json!({"title": title, "description": description, "type": "object", "properties": properties})
}

fn number(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn time(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        }
    })
}

fn vector3(title: &str) -> Value {
    object(
        title,
        "A vector in 3D space",
        json!({"x": number("x"), "y": number("y"), "z": number("z")}),
    )
}

fn pose() -> Value {
    object(
        "foxglove.Pose",
        "A position and orientation in 3D space",
        json!({
            "position": vector3("foxglove.Vector3"),
            "orientation": object(
                "foxglove.Quaternion",
                "Orientation as a quaternion",
                json!({"x": number("x"), "y": number("y"), "z": number("z"), "w": number("w")}),
            ),
        }),
    )
}

fn color() -> Value {
    object(
        "foxglove.Color",
        "A colour, each channel 0 to 1",
        json!({"r": number("red"), "g": number("green"), "b": number("blue"), "a": number("alpha")}),
    )
}

fn array(items: Value, description: &str) -> Value {
    json!({"type": "array", "items": items, "description": description})
}

fn poses_in_frame_schema() -> Value {
    object(
        "foxglove.PosesInFrame",
        "An array of timestamped poses in a reference frame",
        json!({
            "timestamp": time("Timestamp of the poses"),
            "frame_id": {"type": "string", "description": "Frame of reference"},
            "poses": array(pose(), "Poses"),
        }),
    )
}

fn scene_update_schema() -> Value {
    let arrow = object(
        "foxglove.ArrowPrimitive",
        "An arrow",
        json!({
            "pose": pose(),
            "shaft_length": number("Length of the shaft"),
            "shaft_diameter": number("Diameter of the shaft"),
            "head_length": number("Length of the head"),
            "head_diameter": number("Diameter of the head"),
            "color": color(),
        }),
    );
    let cube = object(
        "foxglove.CubePrimitive",
        "A cube",
        json!({"pose": pose(), "size": vector3("foxglove.Vector3"), "color": color()}),
    );
    let text = object(
        "foxglove.TextPrimitive",
        "A text label",
        json!({
            "pose": pose(),
            "billboard": {"type": "boolean", "description": "Always face the camera"},
            "font_size": number("Font size"),
            "scale_invariant": {"type": "boolean", "description": "Constant size on screen"},
            "color": color(),
            "text": {"type": "string", "description": "Text"},
        }),
    );
    let line = object(
        "foxglove.LinePrimitive",
        "A line",
        json!({
            "type": {
                "title": "foxglove.LineType",
                "description": "How the points are connected",
                "oneOf": [
                    {"title": "LINE_STRIP", "const": 0},
                    {"title": "LINE_LOOP", "const": 1},
                    {"title": "LINE_LIST", "const": 2}
                ]
            },
            "pose": pose(),
            "thickness": number("Thickness"),
            "scale_invariant": {"type": "boolean", "description": "Thickness in pixels"},
            "points": array(
                object(
                    "foxglove.Point3",
                    "A point",
                    json!({"x": number("x"), "y": number("y"), "z": number("z")})
                ),
                "Points"
            ),
            "color": color(),
        }),
    );
    let entity = object(
        "foxglove.SceneEntity",
        "A visual element of a 3D scene",
        json!({
            "timestamp": time("Timestamp of the entity"),
            "frame_id": {"type": "string", "description": "Frame of reference"},
            "id": {"type": "string", "description": "Replaces any entity of the same id"},
            "lifetime": {
                "type": "object",
                "title": "duration",
                "description": "Zero: until replaced",
                "properties": {
                    "sec": {"type": "integer"},
                    "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
                }
            },
            "frame_locked": {"type": "boolean", "description": "Follow the frame"},
            "arrows": array(arrow, "Arrows"),
            "cubes": array(cube, "Cubes"),
            "lines": array(line, "Lines"),
            "texts": array(text, "Texts"),
        }),
    );
    object(
        "foxglove.SceneUpdate",
        "An update to the entities of a 3D scene",
        json!({"deletions": array(json!({"type": "object"}), "Entities to delete"), "entities": array(entity, "Entities")}),
    )
}

/// A wall-clock time as Foxglove's `{sec, nsec}`.
pub fn stamp(t: SystemTime) -> Value {
    let d = t.duration_since(UNIX_EPOCH).unwrap_or_default();
    json!({"sec": d.as_secs(), "nsec": d.subsec_nanos()})
}

/// A pose on the ground at `(x, y)` facing `heading` (rad from +x): a rotation about
/// +z by `heading`.
pub fn ground_pose(x: f64, y: f64, heading: f64) -> Value {
    let (s, c) = (heading / 2.0).sin_cos();
    json!({
        "position": {"x": x, "y": y, "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": s, "w": c}
    })
}

/// A `foxglove.PosesInFrame` of `poses` (`[x, y, heading]`).
pub fn poses_in_frame(at: SystemTime, poses: &[[f64; 3]]) -> Value {
    json!({
        "timestamp": stamp(at),
        "frame_id": FRAME,
        "poses": poses.iter().map(|p| ground_pose(p[0], p[1], p[2])).collect::<Vec<_>>(),
    })
}

/// The planned traverse of agent `k` of `snap`: its position, then the goal of each
/// traverse under way or to come (a rescue goes to where its astronaut is), each
/// pose facing the next.
pub fn planned_path(snap: &Snapshot, k: usize) -> Vec<[f64; 3]> {
    let Some(a) = snap.agents.get(k) else {
        return Vec::new();
    };
    let mut points = vec![a.position];
    let steps = a.current.iter().map(|(s, _)| s).chain(a.queue.iter());
    for s in steps {
        match &s.kind {
            StepKind::Goto { to } => points.push(*to),
            StepKind::Rescue { target } => {
                if let Some(t) = snap.agents.iter().find(|b| b.id == *target) {
                    points.push(t.position);
                }
            }
            StepKind::Task { .. } => {}
        }
    }
    let mut out: Vec<[f64; 3]> = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        let heading = match points.get(i + 1) {
            Some(n) if (n[0] - p[0]).hypot(n[1] - p[1]) > 1e-9 => (n[1] - p[1]).atan2(n[0] - p[0]),
            _ => out.last().map_or(a.heading, |q| q[2]),
        };
        out.push([p[0], p[1], heading]);
    }
    out
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn task_color(status: &TaskStatus) -> Value {
    match status {
        TaskStatus::Pending => rgba(0.6, 0.6, 0.6, 0.9),
        TaskStatus::Running { .. } => rgba(1.0, 0.75, 0.1, 1.0),
        TaskStatus::AwaitingApproval { .. } => rgba(0.7, 0.3, 0.9, 1.0),
        TaskStatus::Done => rgba(0.2, 0.8, 0.3, 1.0),
        TaskStatus::Abandoned => rgba(0.9, 0.2, 0.2, 1.0),
    }
}

fn text(x: f64, y: f64, z: f64, s: String) -> Value {
    json!({
        "pose": {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "billboard": true,
        "font_size": 14.0,
        "scale_invariant": true,
        "color": rgba(1.0, 1.0, 1.0, 1.0),
        "text": s
    })
}

/// The `foxglove.SceneUpdate` of `snap`: a task entity per task, an agent entity per
/// agent.
pub fn scene(at: SystemTime, snap: &Snapshot, scenario: &Scenario) -> Value {
    let ts = stamp(at);
    let mut entities = Vec::new();
    for (state, spec) in snap.tasks.iter().zip(&scenario.tasks) {
        let [x, y] = spec.position;
        entities.push(json!({
            "timestamp": ts, "frame_id": FRAME, "id": format!("task/{}", spec.id),
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false,
            "cubes": [{"pose": ground_pose(x, y, 0.0), "size": {"x": 0.8, "y": 0.8, "z": 0.8}, "color": task_color(&state.status)}],
            "texts": [text(x, y, 1.2, format!("{} {}", spec.id, spec.kind))],
        }));
    }
    for a in &snap.agents {
        let [x, y] = a.position;
        let what = crate::ui::view::agent_state(a);
        entities.push(json!({
            "timestamp": ts, "frame_id": FRAME, "id": format!("agent/{}", a.id),
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false,
            "arrows": [{
                "pose": ground_pose(x, y, a.heading), "shaft_length": 0.8, "shaft_diameter": 0.25,
                "head_length": 0.5, "head_diameter": 0.5, "color": rgba(0.2, 0.6, 1.0, 1.0)
            }],
            "texts": [text(x, y, 1.0, format!("{} ({what})", a.id))],
        }));
    }
    json!({"deletions": [], "entities": entities})
}

/// Writes the Foxglove topics from every snapshot until the snapshots end (the
/// mission is over), at most once per [`PERIOD`], and once more at the end.
pub async fn record(log: MissionLog, mut snapshots: watch::Receiver<Snapshot>, scenario: Scenario) {
    let mut trails: Vec<Trail> = Vec::new();
    let mut plans: Vec<Vec<[f64; 3]>> = Vec::new();
    let mut last_write: Option<tokio::time::Instant> = None;
    loop {
        let ended = snapshots.changed().await.is_err();
        let due = last_write.is_none_or(|t| t.elapsed() >= PERIOD);
        if !(due || ended) {
            continue;
        }
        last_write = Some(tokio::time::Instant::now());
        let snap = snapshots.borrow_and_update().clone();
        let now = SystemTime::now();
        for (k, a) in snap.agents.iter().enumerate() {
            if trails.len() <= k {
                trails.push(Trail::new(TRAIL_POINTS, TRAIL_STEP_M));
                plans.push(Vec::new());
            }
            let moved = trails[k].push([a.position[0], a.position[1], a.heading]);
            if moved || trails[k].poses().len() == 1 || ended {
                let path = poses_in_frame(now, trails[k].poses());
                log.record_with_schema(format!("/foxglove/path/{}", a.id), &POSES_IN_FRAME, &path);
            }
            let plan = planned_path(&snap, k);
            if plan != plans[k] {
                let msg = poses_in_frame(now, &plan);
                log.record_with_schema(format!("/foxglove/plan/{}", a.id), &POSES_IN_FRAME, &msg);
                plans[k] = plan;
            }
        }
        log.record_with_schema(
            "/foxglove/scene",
            &SCENE_UPDATE,
            &scene(now, &snap, &scenario),
        );
        if ended {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ground_pose_is_a_turn_about_up_by_the_heading() {
        let p = ground_pose(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        assert_eq!(p["position"]["x"], 1.0);
        assert_eq!(p["position"]["z"], 0.0);
        let (z, w) = (
            p["orientation"]["z"].as_f64().unwrap(),
            p["orientation"]["w"].as_f64().unwrap(),
        );
        assert!((z - 0.5f64.sqrt()).abs() < 1e-12 && (w - 0.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(p["orientation"]["x"], 0.0);
    }

    #[test]
    fn the_schemas_carry_foxgloves_names_and_the_fields_the_messages_use() {
        let poses = poses_in_frame_schema();
        assert_eq!(poses["title"], "foxglove.PosesInFrame");
        let pose = &poses["properties"]["poses"]["items"];
        assert_eq!(pose["title"], "foxglove.Pose");
        assert_eq!(
            pose["properties"]["orientation"]["title"],
            "foxglove.Quaternion"
        );
        let scene = scene_update_schema();
        assert_eq!(scene["title"], "foxglove.SceneUpdate");
        let entity = &scene["properties"]["entities"]["items"]["properties"];
        for key in [
            "arrows",
            "cubes",
            "texts",
            "lines",
            "timestamp",
            "frame_id",
            "id",
        ] {
            assert!(entity.get(key).is_some(), "{key}");
        }
        // Every key a message uses is one its schema names.
        let msg = poses_in_frame(UNIX_EPOCH, &[[0.0, 0.0, 0.0]]);
        for key in msg.as_object().unwrap().keys() {
            assert!(poses["properties"].get(key).is_some(), "{key}");
        }
    }

    #[test]
    fn a_planned_path_runs_from_the_agent_through_its_goals() {
        let scenario = crate::planner::builtin::scenario("thesis-base").expect("built-in");
        let cfg = crate::executive::ExecConfig {
            speedup: 1.0,
            planner: Default::default(),
            monitor: Default::default(),
            team_timeout_s: 30.0,
        };
        let mut snap = crate::executive::Executive::new(scenario, cfg).snapshot();
        let a = &mut snap.agents[1];
        a.position = [0.0, 0.0];
        a.queue = vec![crate::executive::state::Step {
            kind: StepKind::Goto { to: [0.0, 3.0] },
            planned_start_s: 0.0,
            planned_end_s: 1.0,
        }];
        let path = planned_path(&snap, 1);
        assert_eq!(path.len(), 2);
        assert_eq!(&path[0][..2], &[0.0, 0.0]);
        assert!(
            (path[0][2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
            "faces its goal"
        );
        assert_eq!(&path[1][..2], &[0.0, 3.0]);
    }
}
