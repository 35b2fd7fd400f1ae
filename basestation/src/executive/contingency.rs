//! Unexpected events (thesis 4.2.4): help requests, lateness, and the scenario a
//! re-plan starts from.

use std::collections::HashSet;

use protocol::{HelpType, ToAgent};

use super::core::Executive;
use super::event::{ExecEvent, ReplanReason};
use super::lateness::{Lateness, judge};
use super::state::{LinkState, Step, StepKind, TaskStatus, distance};
use crate::ids::{AgentId, TaskId};
use crate::planner::scenario::{ENERGY, HelpRequest, Scenario, is_competence_name};

/// What the contingency rules remember between inputs, beyond each agent's own state:
/// the help each agent's updates last asked for (a request is an edge, not a level),
/// why a request was refused while it stands, and when lateness last re-planned.
#[derive(Debug)]
pub(super) struct Contingencies {
    /// The help of each agent's last update, by agent index.
    last_help: Vec<Option<HelpType>>,
    /// Why each agent's current request was refused, by agent index.
    refused: Vec<Option<String>>,
    /// Mission time of the last lateness re-plan, for the whole team.
    last_late_replan_s: f64,
}

impl Contingencies {
    /// Nothing asked and nothing late yet, for a team of `agents`.
    pub(super) fn new(agents: usize) -> Self {
        Self {
            last_help: vec![None; agents],
            refused: vec![None; agents],
            last_late_replan_s: f64::NEG_INFINITY,
        }
    }

    /// Takes the help that agent `i`'s update carries; whether it differs from the
    /// last (a new request, or one withdrawn). A change ends any refusal.
    pub(super) fn help_changed(&mut self, i: usize, help: &Option<HelpType>) -> bool {
        if self.last_help[i] == *help {
            return false;
        }
        self.last_help[i] = help.clone();
        self.refused[i] = None;
        true
    }

    /// Why agent `i`'s current request was refused, while it stands.
    pub(super) fn refusal(&self, i: usize) -> Option<&str> {
        self.refused[i].as_deref()
    }

    /// Whether a lateness re-plan may start at `now_s`: one per `period_s` for the
    /// whole team, so several agents stuck at once do not queue one re-plan each.
    /// A yes counts as the re-plan.
    fn late_replan_due(&mut self, now_s: f64, period_s: f64) -> bool {
        let due = now_s - self.last_late_replan_s > period_s;
        if due {
            self.last_late_replan_s = now_s;
        }
        due
    }
}

impl Executive {
    /// A new help request. An emergency redirects the nearest life-support agent at
    /// once, before the emergency re-plan returns (thesis 4.2.4: the rescuer must not
    /// wait for the planner); a tool request is planned with the normal budget.
    pub(super) fn on_help(&mut self, i: usize, help: HelpType, at_s: f64) {
        let id = self.agents[i].id.clone();
        let label = match &help {
            HelpType::Emergency => "emergency".to_string(),
            HelpType::Competence(c) => c.to_string(),
        };
        if let Some(reason) = self.help_refusal(i, &help) {
            self.refuse_help(i, label, reason);
            return;
        }
        self.event(ExecEvent::HelpRequested {
            astronaut: id.clone(),
            help: label,
        });
        let emergency = help == HelpType::Emergency;
        self.agents[i].help_open = Some((help, self.mission_s()));
        if !emergency {
            // The helper is planned to where the astronaut is now, so a walking
            // astronaut stops and waits there (dispatch holds its next steps until the
            // helper arrives); a task under way goes on at its own place.
            let walking = matches!(
                self.agents[i].current.as_ref().map(|c| &c.step.kind),
                Some(StepKind::Goto { .. })
            );
            if walking {
                self.abort_current(i);
            }
            self.request_plan(ReplanReason::ToolHelp);
            return;
        }
        self.abort_current(i);
        self.agents[i].queue.clear();
        if let Some(r) = self.nearest_rescuer(i) {
            self.abort_current(r);
            self.agents[r].queue.clear();
            let now = self.mission_s();
            let step = Step {
                kind: StepKind::Rescue { target: id.clone() },
                planned_start_s: now,
                planned_end_s: now + self.agents[r].travel_s(self.agents[i].pos),
            };
            self.start_step(r, step);
            let latency_ms = (self.now_s - at_s).max(0.0) * 1e3;
            let agent = self.agents[r].id.clone();
            self.event(ExecEvent::HelperSent {
                agent,
                target: id,
                latency_ms,
            });
        }
        self.request_plan(ReplanReason::Emergency);
    }

    /// Why agent `i`'s request for `help` cannot be served at all, if it cannot: only an
    /// astronaut can ask for help, and a tool must be a competence name that some other
    /// agent of the team holds. (A holder that is lost or busy may come back; the
    /// planner judges that.) A request refused here never reaches the planner, so it
    /// cannot make a re-plan's scenario invalid.
    fn help_refusal(&self, i: usize, help: &HelpType) -> Option<String> {
        let asker = &self.agents[i];
        if !asker.is_astronaut() {
            return Some(format!(
                "only an astronaut can ask for help, and {} is not one",
                asker.spec.id
            ));
        }
        let HelpType::Competence(competence) = help else {
            return None;
        };
        let competence = competence.as_str();
        if let Some(problem) = tool_problem(competence) {
            return Some(problem);
        }
        let held = (self.agents.iter().enumerate())
            .any(|(j, a)| j != i && a.spec.competences.iter().any(|c| c == competence));
        (!held).then(|| format!("no other agent of the team holds {competence}"))
    }

    /// Refuses astronaut `i`'s request `help` for `reason`: logged, shown on its
    /// interface (the snapshot), and answered with its schedule, which brings no
    /// helper. A request it made before is withdrawn, as the new one replaces it.
    fn refuse_help(&mut self, i: usize, help: String, reason: String) {
        let id = self.agents[i].id.clone();
        self.event(ExecEvent::HelpRefused {
            astronaut: id,
            help,
            reason: reason.clone(),
        });
        self.contingencies.refused[i] = Some(reason);
        self.cancel_help(i);
        if self.agents[i].link == LinkState::Connected {
            self.send_schedule(i);
        }
    }

    /// The life-support agent that reaches astronaut `i` first.
    fn nearest_rescuer(&self, i: usize) -> Option<usize> {
        let at = self.agents[i].pos;
        (0..self.agents.len())
            .filter(|&j| {
                let a = &self.agents[j];
                // Connected: a rescuer behind a dropped link would not hear the Goto.
                // Not already on its way to another astronaut in an emergency: one
                // rescuer stays with one astronaut.
                let rescuing = matches!(
                    a.current.as_ref().map(|c| &c.step.kind),
                    Some(StepKind::Rescue { target })
                        if self.agent_index(target).is_some_and(|t| self.agents[t].in_emergency())
                );
                j != i
                    && a.spec.life_support
                    && a.available()
                    && a.link == LinkState::Connected
                    && !rescuing
            })
            .min_by(|&a, &b| {
                self.agents[a]
                    .travel_s(at)
                    .total_cmp(&self.agents[b].travel_s(at))
            })
    }

    /// Whether astronaut `i` waits for a helper before its next step: it asked for a
    /// tool, and a re-plan is under way or some agent is going or planned to go to it.
    /// When nobody can come, it carries on with its plan.
    pub(super) fn waits_for_helper(&self, i: usize) -> bool {
        if !matches!(self.agents[i].help_open, Some((HelpType::Competence(_), _))) {
            return false;
        }
        let id = &self.agents[i].id;
        self.dispatch.is_planning()
            || self.agents.iter().any(|a| {
                a.current
                    .iter()
                    .map(|c| &c.step)
                    .chain(a.queue.iter())
                    .any(|s| matches!(&s.kind, StepKind::Rescue { target } if target == id))
            })
    }

    /// The helper `i` reached astronaut `t`.
    pub(super) fn help_arrived(&mut self, i: usize, t: usize) {
        let helper = self.agents[i].id.clone();
        let target = self.agents[t].id.clone();
        let Some((help, since)) = self.agents[t].help_open.clone() else {
            return;
        };
        self.event(ExecEvent::HelpArrived {
            agent: helper,
            target,
            wait_s: self.mission_s() - since,
        });
        if help == HelpType::Emergency {
            // Spec "Rescue": the rescuer stays with the astronaut; neither acts again.
            self.agents[i].holding = true;
            self.agents[i].queue.clear();
            self.agents[t].holding = true;
            self.agents[t].queue.clear();
        } else {
            self.agents[t].help_open = None;
        }
    }

    /// A help request was withdrawn: whoever was on the way stops.
    pub(super) fn release_helpers_of(&mut self, astronaut: &AgentId) {
        for j in 0..self.agents.len() {
            let helping = matches!(
                self.agents[j].current.as_ref().map(|c| &c.step.kind),
                Some(StepKind::Rescue { target }) if target == astronaut
            );
            if helping {
                self.abort_current(j);
            }
        }
    }

    /// Late agents: small delays shift the schedule (dispatch already waits on
    /// preconditions, so dependent actions simply start later); large ones re-plan.
    pub(super) fn check_lateness(&mut self) {
        let threshold = self.cfg.monitor.late_replan_s;
        let now = self.mission_s();
        for i in 0..self.agents.len() {
            let Some(active) = &self.agents[i].current else {
                continue;
            };
            if let StepKind::Task { task, .. } = active.step.kind {
                let planned_s = active.step.planned_end_s - active.step.planned_start_s;
                let overdue_at = active.started_s + 2.0 * planned_s + threshold;
                if now > overdue_at {
                    self.task_overdue(i, task, now - active.started_s);
                }
                continue;
            }
            // Judged on the step's own duration from when it actually started, so a
            // late start caused by a partner is not counted twice.
            let planned_end =
                active.started_s + (active.step.planned_end_s - active.step.planned_start_s);
            let verdict = judge(
                &self.agents[i].progress,
                planned_end,
                threshold,
                self.agents[i].spec.speed,
            );
            let id = self.agents[i].id.clone();
            match verdict {
                Lateness::OnTime => {
                    if self.agents[i].delay_s != 0.0 {
                        self.set_delay(i, 0.0);
                    }
                }
                Lateness::Shift(d) => {
                    if (d - self.agents[i].delay_s).abs() >= 5.0 {
                        self.event(ExecEvent::Late {
                            agent: id,
                            delay_s: d,
                            action: "shift".into(),
                        });
                    }
                    if (d - self.agents[i].delay_s).abs() >= 5.0 || self.agents[i].delay_s == 0.0 {
                        self.set_delay(i, d);
                    }
                }
                Lateness::Replan(d) => {
                    self.agents[i].delay_s = d;
                    if self.contingencies.late_replan_due(now, threshold) {
                        self.event(ExecEvent::Late {
                            agent: id,
                            delay_s: d,
                            action: "replan".into(),
                        });
                        self.request_plan(ReplanReason::Late);
                    }
                }
                Lateness::Stalled(d) => self.plan_around_stalled(i, d),
            }
        }
    }

    /// Agent `i` has not reported `task` done `running_s` after it started, twice its
    /// planned duration and the re-plan threshold later: the agent has lost it (a
    /// restart that forgot the step, a report lost with a link). Waiting on would hold
    /// the mission open for ever, so the task fails, with that reason, and is planned
    /// again; the agent is told to stop what it may still be doing.
    fn task_overdue(&mut self, i: usize, task: usize, running_s: f64) {
        let id = self.agents[i].id.clone();
        let members = match &self.tasks[task].status {
            TaskStatus::Running { members, .. } => members.clone(),
            _ => vec![id.clone()],
        };
        if self.agents[i].link == LinkState::Connected {
            self.send(&id, ToAgent::Stop);
        }
        let reason = format!("no report of the task {running_s:.0} s after it started");
        self.task_failed(task, &members, &id, &reason);
    }

    /// Agent `i` stands still on its traverse, `delay_s` late: its traverse ends, and
    /// the team is re-planned without it (planning it in would give it the same
    /// traverse again) until it moves. A rescue it was on goes to another rescuer at
    /// the emergency's budget.
    fn plan_around_stalled(&mut self, i: usize, delay_s: f64) {
        let id = self.agents[i].id.clone();
        let rescuing = matches!(
            self.agents[i].current.as_ref().map(|c| &c.step.kind),
            Some(StepKind::Rescue { target })
                if self.agent_index(target).is_some_and(|t| self.agents[t].in_emergency())
        );
        self.event(ExecEvent::Stalled { agent: id, delay_s });
        self.abort_current(i);
        self.agents[i].queue.clear();
        self.agents[i].delay_s = 0.0;
        self.agents[i].stalled_at = Some(self.agents[i].pos);
        self.request_plan(if rescuing {
            ReplanReason::Emergency
        } else {
            ReplanReason::Late
        });
    }

    /// A stalled agent `i` that has moved clearly away from where it stood is planned
    /// in again.
    pub(super) fn check_moving_again(&mut self, i: usize) {
        let Some(at) = self.agents[i].stalled_at else {
            return;
        };
        let moved_m = (2.0 * self.cfg.monitor.arrival_tolerance_m).max(1.0);
        if distance(at, self.agents[i].pos) <= moved_m {
            return;
        }
        self.agents[i].stalled_at = None;
        let id = self.agents[i].id.clone();
        self.event(ExecEvent::MovingAgain { agent: id });
        self.request_plan(ReplanReason::AgentBack);
    }

    /// The scenario as the mission stands: current positions and energies, tasks done
    /// (and those under way, which their agents finish first), agents that cannot act,
    /// open help requests; abandoned tasks and those that need them are left out.
    pub(super) fn replan_scenario(&self) -> Scenario {
        let mut s = self.scenario.clone();
        for (spec, a) in s.agents.iter_mut().zip(&self.agents) {
            if a.reported {
                // Positions are within the map (updates beyond it are dropped); an
                // energy reported above the scenario's bound counts as the bound.
                spec.position = a.pos;
                spec.energy = a.energy.clamp(0.0, ENERGY.max);
            }
        }
        let abandoned = self.abandoned_closure();
        s.tasks.retain(|t| !abandoned.contains(t.id.as_str()));
        s.state.done = self
            .tasks
            .iter()
            .filter(|t| !matches!(t.status, TaskStatus::Pending | TaskStatus::Abandoned))
            .filter(|t| !abandoned.contains(&t.id))
            .map(|t| t.id.to_string())
            .collect();
        s.state.disabled = self.disabled_ids().into_iter().map(String::from).collect();
        s.state.help = self
            .agents
            .iter()
            .filter(|a| a.is_astronaut() && !a.holding && !a.left)
            .filter(|a| !s.state.disabled.contains(&a.spec.id))
            .filter_map(|a| {
                let (help, _) = a.help_open.as_ref()?;
                let kind = match help {
                    HelpType::Emergency => HelpRequest::EMERGENCY.to_string(),
                    // Refused when asked; kept out here too, so no request can ever
                    // make the scenario unplannable.
                    HelpType::Competence(c) if tool_problem(c).is_some() => return None,
                    HelpType::Competence(c) => c.to_string(),
                };
                Some(HelpRequest {
                    astronaut: a.spec.id.clone(),
                    kind,
                })
            })
            .collect();
        s
    }

    /// Abandoned tasks and every task that needs one of them.
    fn abandoned_closure(&self) -> HashSet<TaskId> {
        let mut out: HashSet<TaskId> = self
            .tasks
            .iter()
            .filter(|t| t.status == TaskStatus::Abandoned)
            .map(|t| t.id.clone())
            .collect();
        loop {
            let more: Vec<TaskId> = self
                .scenario
                .tasks
                .iter()
                .filter(|t| {
                    !out.contains(t.id.as_str()) && t.after.iter().any(|d| out.contains(d.as_str()))
                })
                .map(|t| TaskId::from(&t.id))
                .collect();
            if more.is_empty() {
                return out;
            }
            out.extend(more);
        }
    }
}

/// Why `competence` can never be a tool request the planner takes, if it cannot: it is
/// no competence name, or it reads as the emergency kind (the scenario's help list
/// would take it for a rescue, or refuse it).
fn tool_problem(competence: &str) -> Option<String> {
    if !is_competence_name(competence) {
        return Some(format!(
            "\"{competence}\" is not a competence name (upper-case A-Z 0-9 _): no agent can bring it"
        ));
    }
    competence
        .eq_ignore_ascii_case(HelpRequest::EMERGENCY)
        .then(|| {
            format!("\"{competence}\" names no tool: ask for a rescue with the emergency call")
        })
}
