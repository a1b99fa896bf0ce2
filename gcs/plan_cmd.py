"""`gcs plan`: plan a scenario or a user's area, verify it, and write plan.json and figures."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import TextIO

from planner.area import Area, AreaError
from planner.area_doc import area_from_doc
from planner.lawnmower import plan_lawnmower
from planner.plan import Plan
from planner.pso_planner import PlannerSettings, plan_pso
from planner.scenarios import SCENARIOS, scenario
from planner.verify import VerificationReport, verify_plan


class ProgressBar:
    """A one-line progress bar on a stream (stderr), redrawn in place."""

    def __init__(self, stream: TextIO, width: int = 30) -> None:
        self.stream = stream
        self.width = width
        self.started = time.monotonic()
        self.last = -1.0

    def __call__(self, fraction: float, label: str) -> None:
        """Redraw for `fraction` done (0..1) with a short label."""
        now = time.monotonic()
        if fraction < 1.0 and now - self.last < 0.1:
            return
        self.last = now
        filled = int(round(self.width * min(max(fraction, 0.0), 1.0)))
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\rplanning [{bar}] {100 * fraction:5.1f} % "
                          f"{now - self.started:6.1f} s  {label:<24}")
        self.stream.flush()

    def finish(self) -> None:
        """End the bar's line."""
        self.stream.write("\n")
        self.stream.flush()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `gcs plan`."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scenario", choices=sorted(SCENARIOS), default=None,
                       help="a named scenario (default paper-20x20)")
    where.add_argument("--area", type=Path, help="a JSON area file (see README)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("out"))
    p.add_argument("--planner", choices=["pso", "lawnmower"], default="pso")
    p.add_argument("--variant", choices=["mpso", "pso"], default="mpso",
                   help="mPSO (0.8, 2.0, 2.0) or conventional PSO (0.7298, 1.496, 1.496)")
    p.add_argument("--particles", type=int, default=64)
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--waypoints", type=int, default=8, help="waypoints per sortie")
    p.add_argument("--vehicles", type=int, default=None)
    p.add_argument("--processes", action="store_true",
                   help="run each vehicle's planner agent in its own process")
    p.add_argument("--no-figures", action="store_true")


def load_area(args: argparse.Namespace) -> tuple[Area, int, str]:
    """The area, fleet size and a name from --scenario or --area."""
    if args.area is not None:
        try:
            doc = json.loads(args.area.read_text())
        except OSError as exc:
            raise AreaError(f"cannot read area file {args.area}: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise AreaError(f"{args.area}: not valid JSON (line {exc.lineno}, column "
                            f"{exc.colno}: {exc.msg})") from None
        area, vehicles = area_from_doc(doc)
        return area, args.vehicles or vehicles or 4, args.area.stem
    s = scenario(args.scenario or "paper-20x20")
    return s.area, args.vehicles or s.vehicles, s.name


def flight_table(plan: Plan, report: VerificationReport) -> list[str]:
    """The paper's Table 6 for this plan, with coverage and the constraint verdicts."""
    lines = [f"{'UAV':<6} {'start s':>8} {'2-D m':>9} {'2-D s':>8} {'3-D m':>9} {'3-D s':>8} "
             f"{'sorties':>7}"]
    for v, s in zip(plan.vehicles, report.vehicles, strict=True):
        lines.append(f"{v.id:<6} {s.start_time_s:8.1f} {s.length_2d_m:9.0f} "
                     f"{s.flight_time_2d_s:8.1f} {s.length_3d_m:9.0f} {s.flight_time_s:8.1f} "
                     f"{len(v.sortie_starts):7d}")
    lines.append(f"coverage {100 * report.coverage:.1f} % of {report.required_cells} required "
                 f"cells; makespan {report.makespan_s:.1f} s; importance-weighted mean time "
                 f"to first coverage {report.weighted_mean_first_coverage_s:.1f} s")
    kinds = [("AC", "terrain"), ("RAC", "zone"), ("TAC", "turn"), ("OAC", "area"),
             ("ALT", "altitude"), ("CRC", "coverage"), ("CA", "separation")]
    lines.append("constraint violations: " + "  ".join(
        f"{name} {report.count(kind)}" for name, kind in kinds))
    return lines


def write_mission_files(plan: Plan, out: Path) -> list[Path]:
    """QGroundControl .plan and Mission Planner .waypoints files, one pair per vehicle."""
    from mavlink_bridge.convert import mission_for_vehicle
    from mavlink_bridge.files import export_qgc_plan, export_waypoints

    folder = out / "missions"
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for k, v in enumerate(plan.vehicles):
        mission = mission_for_vehicle(plan, k)
        home = mission.mission[0]
        doc = export_qgc_plan(mission, (home.x_lat_deg, home.y_lon_deg, home.z_m),
                              plan.constraints.speed_mps)
        path = folder / f"{v.id}.plan"
        path.write_text(json.dumps(doc, indent=1))
        wp = folder / f"{v.id}.waypoints"
        wp.write_text(export_waypoints(mission.mission))
        written += [path, wp]
    return written


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    """Plan, verify, print the table, write the files; 0 when verified, 1 when not."""
    area, vehicles, name = load_area(args)
    if args.planner == "pso":
        settings = PlannerSettings.build(args.particles, args.iterations, args.variant,
                                         args.waypoints, args.processes)
        bar = ProgressBar(stderr)
        started = time.perf_counter()
        plan = plan_pso(area, vehicles, settings=settings, seed=args.seed, progress=bar)
        bar.finish()
    else:
        started = time.perf_counter()
        plan = plan_lawnmower(area, vehicles)
    elapsed = time.perf_counter() - started
    doc = plan.to_json()
    report = verify_plan(doc)
    doc["metrics"]["verification"] = report.to_dict()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(doc, indent=1))
    written = [out / "plan.json"]
    if plan.history:
        (out / "history.json").write_text(json.dumps(plan.history))
        written.append(out / "history.json")
    written += write_mission_files(plan, out)
    if not args.no_figures:
        from gcs.figures import write_figures

        written += write_figures(doc, plan.history or None, out)
    print(f"{name}: {plan.planner} plan for {vehicles} vehicles in {elapsed:.2f} s "
          f"(seed {args.seed})", file=stdout)
    for line in flight_table(plan, report):
        print(line, file=stdout)
    for line in report.summary_lines():
        print(line, file=stdout)
    print(f"wrote {len(written)} files to {out}/", file=stdout)
    return 0 if report.ok else 1
