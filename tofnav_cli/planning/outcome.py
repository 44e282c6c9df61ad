"""What planning is asked and what it gives: the options, the plan on one costmap, the replanning of a run."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from tofnav_cli.config import GlobalPlannerConfig, LocalPlannerConfig
from tofnav_cli.errors import InputError
from tofnav_cli.planning.global_planner import PLANNERS, GlobalPlan, Pose
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.local_planner import LOCAL_PLANNERS, LocalResult, Metric


@dataclass(frozen=True)
class PlanOptions:
    """What the command line chooses; ``None`` falls back to the configuration, ``local="none"`` drives no
    local planner."""

    planner: str | None = None
    local: str | None = None
    use_bspline: bool = True
    allow_unknown: bool | None = None
    tolerance: float | None = None

    def global_method(self, config: GlobalPlannerConfig) -> str:
        method = self.planner or config.planner
        if method not in PLANNERS:
            raise InputError(f"--planner {method}: expected one of {', '.join(PLANNERS)}")
        return method

    def local_method(self, config: LocalPlannerConfig) -> str | None:
        """The local planner to drive the plan with; None for none."""
        method = self.local or config.planner
        if method == "none":
            return None
        if method not in LOCAL_PLANNERS:
            raise InputError(f"--local {method}: expected one of {', '.join(LOCAL_PLANNERS)} or none")
        return method

    def check(self, global_config: GlobalPlannerConfig, local_config: LocalPlannerConfig) -> None:
        self.global_method(global_config)
        self.local_method(local_config)


@dataclass
class PlanOutcome:
    """The plan on one costmap, the simulated drive along it and, for lattice, the B-spline plan."""

    grid: PlanningGrid
    start: Pose
    goal: Pose
    plan: GlobalPlan
    local: LocalResult | None = None
    reference: GlobalPlan | None = None

    def summary(self) -> PlanSummary:
        return PlanSummary(
            success=self.local.reached if self.local is not None else True,
            length_m=self.plan.length_m,
            cost=self.plan.cost,
            planning_ms=self.plan.planning_ms,
            global_plan=self.plan.summary(self.start, self.goal),
            frame_id=self.grid.frame_id,
            costmap_stamp_ns=self.grid.stamp_ns,
            metrics=self.local.metrics if self.local is not None else None,
            bspline_reference=self.reference.summary(self.start, self.goal) if self.reference is not None else None,
        )


@dataclass(frozen=True)
class ReplanEvent:
    """One costmap of a run at which a plan was made (or tried): why, and its length or the error."""

    stamp_ns: int
    reason: str
    planned: bool
    length_m: float | None = None
    error: str | None = None

    def to_json(self) -> dict[str, object]:
        return {k: v for k, v in asdict(self).items() if v is not None}


@dataclass
class PlanSummary:
    """What ``tofnav plan --json`` prints; ``output``, ``replans`` and ``report`` are set by the command."""

    success: bool
    length_m: float
    cost: float
    planning_ms: float
    global_plan: dict[str, float | int | str]
    frame_id: str
    costmap_stamp_ns: int
    metrics: dict[str, Metric] | None = None
    bspline_reference: dict[str, float | int | str] | None = None
    output: str | None = None
    replans: list[ReplanEvent] | None = None
    report: str | None = None

    def to_json(self) -> dict[str, object]:
        """The JSON object: the global plan under ``global``; the keys of what is absent are left out."""
        out: dict[str, object] = {
            "success": self.success,
            "length_m": self.length_m,
            "cost": self.cost,
            "planning_ms": self.planning_ms,
            "global": self.global_plan,
            "frame_id": self.frame_id,
            "costmap_stamp_ns": self.costmap_stamp_ns,
            "metrics": self.metrics,
            "bspline_reference": self.bspline_reference,
            "output": self.output,
            "replans": None if self.replans is None else [e.to_json() for e in self.replans],
            "report": self.report,
        }
        return {k: v for k, v in out.items() if v is not None}


@dataclass
class Replanning:
    """Every costmap of a run with the plan in force after it; ``events`` says why each plan was made."""

    grids: list[PlanningGrid]
    plans: list[tuple[int, GlobalPlan]] = field(default_factory=list)
    events: list[ReplanEvent] = field(default_factory=list)
    final: PlanOutcome | None = None
