//! Small delays move the schedule instead of re-planning (thesis 4.2.4). The plan's
//! times stay as planned; what the UI and the agents are shown adds each step's
//! shift: an agent's predicted delay carries through its later steps, a task starts
//! no earlier than its latest member can get there, and a task waits for the tasks
//! it comes `after`.

use std::collections::HashMap;

use super::core::Executive;
use super::state::StepKind;

impl Executive {
    /// How far, mission s, each queued step of each agent is moved by the delays
    /// predicted now (same shape as the queues).
    pub(super) fn step_shifts(&self) -> Vec<Vec<f64>> {
        let mut task_shift: HashMap<usize, f64> = HashMap::new();
        let mut out: Vec<Vec<f64>> = Vec::new();
        // Each pass can only raise a task's shift, and a shift comes from a chain of
        // distinct tasks, so a pass per task (and one more) reaches the fixed point.
        for _ in 0..=self.tasks.len() {
            let mut changed = false;
            out.clear();
            for a in &self.agents {
                let mut s = a.delay_s.max(0.0);
                let mut row = Vec::with_capacity(a.queue.len());
                for step in &a.queue {
                    if let StepKind::Task { task, .. } = step.kind {
                        let deps = self.scenario.tasks[task].after.iter().filter_map(|d| {
                            let k = self.task_index(d)?;
                            task_shift.get(&k).copied()
                        });
                        s = deps.fold(s, f64::max);
                        let t = task_shift.entry(task).or_insert(0.0);
                        if s > *t + 1e-9 {
                            *t = s;
                            changed = true;
                        }
                        s = s.max(*t);
                    }
                    row.push(s);
                }
                out.push(row);
            }
            if !changed {
                break;
            }
        }
        out
    }

    /// Agent `i`'s predicted delay becomes `delay_s`: every agent whose shown
    /// schedule moves is sent it again.
    pub(super) fn set_delay(&mut self, i: usize, delay_s: f64) {
        let before = self.step_shifts();
        self.agents[i].delay_s = delay_s;
        let after = self.step_shifts();
        for (j, (b, a)) in before.iter().zip(&after).enumerate() {
            let moved = b.iter().zip(a).any(|(x, y)| (x - y).abs() > 1e-6);
            if moved && self.agents[j].link == super::state::LinkState::Connected {
                self.send_schedule(j);
            }
        }
    }
}
