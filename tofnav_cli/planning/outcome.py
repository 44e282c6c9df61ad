"""What planning is asked and what it gives: the options, the plan on one costmap, the replanning of a run."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from tofnav_cli.errors import InputError
from tofnav_cli.planning.global_planner import PLANNERS, GlobalPlan, Pose
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.local_planner import LOCAL_PLANNERS, LocalResult


@dataclass
class PlanOptions:
    """What the command line chooses; ``None`` falls back to the configuration."""

    planner: str = "dijkstra"
    local: str | None = "dwa"
    use_bspline: bool = True
    allow_unknown: bool | None = None
    tolerance: float | None = None

    def check(self) -> None:
        if self.planner not in PLANNERS:
            raise InputError(f"--planner {self.planner}: expected one of {', '.join(PLANNERS)}")
        if self.local is not None and self.local not in LOCAL_PLANNERS:
            raise InputError(f"--local {self.local}: expected one of {', '.join(LOCAL_PLANNERS)}")


@dataclass
class PlanOutcome:
    """The plan on one costmap, the simulated drive along it and, for lattice, the B-spline plan."""

    grid: PlanningGrid
    start: Pose
    goal: Pose
    plan: GlobalPlan
    local: LocalResult | None = None
    reference: GlobalPlan | None = None

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "success": self.local.reached if self.local is not None else True,
            "length_m": self.plan.length_m,
            "cost": self.plan.cost,
            "planning_ms": self.plan.planning_ms,
            "global": self.plan.summary(self.start, self.goal),
            "frame_id": self.grid.frame_id,
            "costmap_stamp_ns": self.grid.stamp_ns,
        }
        if self.local is not None:
            out["metrics"] = self.local.metrics
        if self.reference is not None:
            out["bspline_reference"] = self.reference.summary(self.start, self.goal)
        return out


@dataclass
class Replanning:
    """Every costmap of a run with the plan in force after it; ``events`` says why each plan was made."""

    grids: list[PlanningGrid]
    plans: list[tuple[int, GlobalPlan]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    final: PlanOutcome | None = None
