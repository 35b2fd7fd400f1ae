#!/usr/bin/env python3
"""Side-by-side benchmark of `basestation plan` against OR-Tools routing.

Generates coalition-free scenarios with `basestation scenario random --solo` (24, 50
and 100 tasks; with and without energy limits; a few precedence links), models each
in OR-Tools routing and runs both planners at the same time limits. Both plans are
checked with `basestation check-plan`. OR-Tools cannot model coalitions (several
agents arriving together for one task), so the instances have none.

The OR-Tools model: one vehicle per agent, starting where the agent stands and ending
anywhere; every task is an optional visit whose drop penalty is its value times a
constant larger than any makespan (the spec scores value first); a time dimension with
each vehicle's travel times plus the task durations as service times, with waiting
allowed (for precedence); energy as a capacity-like dimension (each vehicle's traverse
energy plus the task energy, capacity the agent's energy); the global span of the time
dimension as the makespan cost; guided local search. An OR-Tools solution is re-timed
by the spec's rules (a task starts at its agent's arrival or when its `after` tasks
end) before it is checked, so both plans are judged by the same validator.

Not run by CI. Set up once:

    python3 -m venv /tmp/ortools-venv && /tmp/ortools-venv/bin/pip install ortools

then, from the repository root, after `cargo build --release -p basestation`:

    /tmp/ortools-venv/bin/python basestation/bench/ortools_compare.py

Options: --basestation PATH (default target/release/basestation), --limits-ms
100,1000,10000, --seed 1, --threads 1 (of `basestation plan`; OR-Tools uses one).
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

try:
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2
except ImportError:
    sys.exit("ortools is not installed - see the set-up line at the top of this file")

# Times and energies are integers in OR-Tools: milliseconds and milli-units.
SCALE = 1000
# Penalty per unit of value for leaving a task out: above any span in milliseconds.
DROP_PENALTY = 10**9
UNLIMITED_ENERGY = 1e6
CASES = [(24, 200.0), (24, None), (50, 200.0), (50, None), (100, 200.0), (100, None)]
PRECEDENCE = 0.05


def run(cmd, check=True):
    """Runs `cmd`, returning its stdout; exits with its stderr when it fails."""
    out = subprocess.run(cmd, capture_output=True, text=True)
    if check and out.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{out.stderr}")
    return out


def generate(bs, tasks, energy, seed, path):
    """Writes a coalition-free random scenario to `path` and returns it."""
    e = UNLIMITED_ENERGY if energy is None else energy
    out = run([bs, "scenario", "random", "--tasks", str(tasks), "--seed", str(seed),
               "--solo", "--energy", str(e), "--precedence", str(PRECEDENCE), "--json"])
    with open(path, "w") as f:
        f.write(out.stdout)
    return json.loads(out.stdout)


def check(bs, scenario_path, plan):
    """Checks `plan` with `basestation check-plan`; (valid, message)."""
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(plan, f)
        path = f.name
    out = run([bs, "check-plan", "--scenario", scenario_path, "--plan", path], check=False)
    os.unlink(path)
    return out.returncode == 0, (out.stdout + out.stderr).strip().splitlines()[:1]


def ours(bs, scenario_path, limit_ms, threads):
    out = run([bs, "plan", "--scenario", scenario_path, "--time-limit-ms", str(limit_ms),
               "--threads", str(threads), "--json"])
    return json.loads(out.stdout)


def distance(a, b):
    return math.hypot(a[0] - b[0], a[1] - b[1])


def ortools_routes(s, limit_ms, first="LOCAL_CHEAPEST_INSERTION"):
    """Solves `s` with OR-Tools in `limit_ms`; one list of task indices per agent, or
    None when it found no solution in time."""
    agents, tasks = s["agent"], s["task"]
    na, nt = len(agents), len(tasks)
    # Nodes: agent starts 0..na, tasks na..na+nt, one free end node per agent after.
    pos = [a["position"] for a in agents] + [t["position"] for t in tasks] + [None] * na
    n = len(pos)
    starts = list(range(na))
    ends = [na + nt + v for v in range(na)]
    manager = pywrapcp.RoutingIndexManager(n, na, starts, ends)
    routing = pywrapcp.RoutingModel(manager)
    index_of = {t["id"]: k for k, t in enumerate(tasks)}

    def task_of(node):
        return node - na if na <= node < na + nt else None

    def transit(v, kind):
        """A transit matrix of vehicle `v` (C++ evaluates it: a Python callback per
        arc would make OR-Tools far slower than it is)."""
        a = agents[v]
        rows = []
        for fi in range(n):
            ti = task_of(fi)
            row = []
            for fj in range(n):
                # Ending costs nothing: the end nodes have no position.
                d = 0.0 if pos[fi] is None or pos[fj] is None else distance(pos[fi], pos[fj])
                if kind == "time":
                    service = tasks[ti]["duration"] if ti is not None else 0.0
                    row.append(int(math.ceil((service + d / a["speed"]) * SCALE)))
                else:
                    work = tasks[ti]["energy"] if ti is not None else 0.0
                    row.append(int(math.ceil((work + d * a["energy_per_meter"]) * SCALE)))
            rows.append(row)
        return routing.RegisterTransitMatrix(rows)

    time_cbs = [transit(v, "time") for v in range(na)]
    energy_cbs = [transit(v, "energy") for v in range(na)]
    horizon = 10**9
    routing.AddDimensionWithVehicleTransits(time_cbs, horizon, horizon, True, "time")
    time_dim = routing.GetDimensionOrDie("time")
    time_dim.SetGlobalSpanCostCoefficient(100)
    capacities = [int(math.floor(a["energy"] * SCALE)) for a in agents]
    routing.AddDimensionWithVehicleTransitAndCapacity(energy_cbs, 0, capacities, True, "energy")
    for v in range(na):
        routing.SetArcCostEvaluatorOfVehicle(time_cbs[v], v)
    for k, t in enumerate(tasks):
        index = manager.NodeToIndex(na + k)
        unable = [v for v, a in enumerate(agents)
                  if not set(t["competences"]) <= set(a["competences"])]
        if unable:
            routing.VehicleVar(index).RemoveValues(unable)
        routing.AddDisjunction([index], int(t.get("value", 1.0) * DROP_PENALTY))
    solver = routing.solver()
    for k, t in enumerate(tasks):
        for p in t.get("after", []):
            pk = index_of[p]
            ti, pi = manager.NodeToIndex(na + k), manager.NodeToIndex(na + pk)
            solver.Add(routing.ActiveVar(ti) <= routing.ActiveVar(pi))
            dur = int(math.ceil(tasks[pk]["duration"] * SCALE))
            solver.Add(time_dim.CumulVar(pi) + dur <= time_dim.CumulVar(ti))
            # Side constraints on cumuls need them fixed by the finalizer, or no
            # first solution is ever completed.
            routing.AddVariableMinimizedByFinalizer(time_dim.CumulVar(pi))
            routing.AddVariableMinimizedByFinalizer(time_dim.CumulVar(ti))
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy, first)
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    params.time_limit.FromMilliseconds(limit_ms)
    solution = routing.SolveWithParameters(params)
    if solution is None:
        return None
    routes = []
    for v in range(na):
        i, route = routing.Start(v), []
        while not routing.IsEnd(i):
            t = task_of(manager.IndexToNode(i))
            if t is not None:
                route.append(t)
            i = solution.Value(routing.NextVar(i))
        routes.append(route)
    return routes


def plan_of_routes(s, routes, elapsed_ms):
    """The spec's plan JSON for `routes`, timed by the spec's rules."""
    agents, tasks = s["agent"], s["task"]
    index_of = {t["id"]: k for k, t in enumerate(tasks)}
    end, actions = {}, []
    cursor = [0] * len(agents)
    free = [0.0] * len(agents)
    at = [a["position"] for a in agents]
    progress = True
    while progress:
        progress = False
        for v, route in enumerate(routes):
            if cursor[v] == len(route):
                continue
            k = route[cursor[v]]
            t = tasks[k]
            if any(index_of[p] not in end for p in t.get("after", [])):
                continue
            a = agents[v]
            d = distance(at[v], t["position"])
            arrive = free[v] + d / a["speed"]
            if d > 0:
                actions.append({"kind": "goto", "agents": [a["id"]], "to": t["position"],
                                "start_s": round(free[v], 6), "end_s": round(arrive, 6)})
            start = max([arrive] + [end[index_of[p]] for p in t.get("after", [])])
            finish = start + t["duration"]
            actions.append({"kind": "execute", "agents": [a["id"]], "task": t["id"],
                            "start_s": round(start, 6), "end_s": round(finish, 6)})
            end[k], free[v], at[v] = finish, finish, t["position"]
            cursor[v] += 1
            progress = True
    actions.sort(key=lambda x: x["start_s"])
    done = set(end)
    return {
        "scenario": s["name"],
        "tasks_done": len(done),
        "value": sum(tasks[k].get("value", 1.0) for k in done),
        "makespan_s": round(max(end.values(), default=0.0), 6),
        "rescue_arrival_s": None,
        "elapsed_ms": elapsed_ms,
        "expansions": 0,
        "partial_plans": 0,
        "exhausted": False,
        "unassigned": [{"task": t["id"], "reason": "not in the OR-Tools solution"}
                       for k, t in enumerate(tasks) if k not in done],
        "actions": actions,
    }


def ahead(a, b):
    """Who is ahead by the spec's score: value, then makespan."""
    if a is None and b is None:
        return "-"
    if b is None:
        return "ours"
    if a is None:
        return "OR-Tools"
    if abs(a["value"] - b["value"]) > 1e-9:
        return "ours" if a["value"] > b["value"] else "OR-Tools"
    if abs(a["makespan_s"] - b["makespan_s"]) <= 1e-3:
        return "equal"
    return "ours" if a["makespan_s"] < b["makespan_s"] else "OR-Tools"


def cell(p, valid):
    if p is None:
        return "no solution"
    return f"{p['tasks_done']} / {p['makespan_s']:.1f}" + ("" if valid else " (INVALID)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--basestation", default="target/release/basestation")
    ap.add_argument("--limits-ms", default="100,1000,10000")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    bs = args.basestation
    if not os.path.exists(bs):
        sys.exit(f"no {bs} - run cargo build --release -p basestation or pass --basestation")
    limits = [int(x) for x in args.limits_ms.split(",")]
    tmp = tempfile.mkdtemp(prefix="ortools-compare-")
    print("OR-Tools cannot model coalitions, so every instance is coalition-free "
          "(`scenario random --solo`).")
    print(f"basestation plan --threads {args.threads}; OR-Tools routing, one thread, "
          "guided local search. Cells: tasks done / makespan (s).\n")
    print("| tasks | energy | limit | ours | OR-Tools | ahead | load avg (1 min) |")
    print("|---|---|---|---|---|---|---|")
    for tasks, energy in CASES:
        path = os.path.join(tmp, f"solo-{tasks}-{'limited' if energy else 'unlimited'}.json")
        s = generate(bs, tasks, energy, args.seed, path)
        for limit in limits:
            load = os.getloadavg()[0]
            mine = ours(bs, path, limit, args.threads)
            mine_ok, _ = check(bs, path, mine)
            routes = ortools_routes(s, limit)
            theirs = None if routes is None else plan_of_routes(s, routes, float(limit))
            theirs_ok = theirs is None or check(bs, path, theirs)[0]
            load = max(load, os.getloadavg()[0])
            # A plan the validator refuses counts as no plan.
            score_mine = mine if mine_ok else None
            score_theirs = theirs if theirs_ok else None
            label = f"{energy:g}" if energy else "unlimited"
            print(f"| {tasks} | {label} | {limit} ms | {cell(mine, mine_ok)} | "
                  f"{cell(theirs, theirs_ok)} | {ahead(score_mine, score_theirs)} | {load:.2f} |",
                  flush=True)
    print(f"\nload average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
