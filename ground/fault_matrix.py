"""The fault-injection matrix: every fault of params/faults.py flown in SITL, judged, tabulated.

    python -m ground.fault_matrix [--seed 1] [--out runs/faults] [--only NAME ...]

Each row (:data:`MATRIX`) is one run of ``ground.launcher.launch`` -- a hover at 1 m given a fault at
6 s (2.2 s into the hold), or a circle over a radio that loses 10, 30 or 60 % of its packets -- judged by
ground/fault_criteria.py.  Writes ``results.json`` (every measured number) and ``results.md`` (the table:
scenario, fault, criterion, measured, limit, pass; then the headline numbers per fault) into ``--out``;
exits 1 when a criterion failed.  ``make experiments`` runs it (docs/faults.md has the criteria).
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from .launcher import launch, sigterm_as_interrupt


RMS_LIMIT_M = 0.05      # issue 9: with 30 % radio loss the circle stays within 5 cm RMS


@dataclass(frozen=True)
class Row:
    name: str
    scenario: str
    faults: tuple = ()
    radio_loss: float | None = None
    rms_limit: float | None = None     # a radio-loss row's criterion (None: only that it ends safe)


MATRIX = (
    Row("firmware-kill", "hover", ("firmware-kill@6",)),
    Row("firmware-hang", "hover", ("firmware-hang@6",)),
    Row("ground-kill", "hover", ("ground-kill@6",)),
    Row("logger-kill", "hover", ("logger-kill@6",)),
    Row("radio-blackout", "hover", ("radio-blackout@6,for=2",)),
    Row("radio-corrupt", "hover", ("radio-corrupt@6,for=2,ber=0.0001",)),
    Row("radio-latency", "hover", ("radio-latency@6,for=2,delay=0.2",)),
    Row("mocap-dropout", "hover", ("mocap-dropout@6,for=1",)),
    Row("mocap-freeze", "hover", ("mocap-freeze@6,for=1",)),
    Row("ahrs-dropout", "hover", ("ahrs-dropout@6,for=1",)),
    Row("ahrs-nan", "hover", ("ahrs-nan@6,for=1",)),
    Row("ahrs-freeze", "hover", ("ahrs-freeze@6,for=1",)),
    Row("rotor-loss", "hover", ("rotor-loss@6,rotor=1",)),
    Row("servo-stuck", "hover", ("servo-stuck@6,servo=1",)),
    Row("thrust-sag", "hover", ("thrust-sag@5,fraction=0.8,ramp=3",)),
    Row("radio-loss-10", "circle", radio_loss=0.10, rms_limit=RMS_LIMIT_M),
    Row("radio-loss-30", "circle", radio_loss=0.30, rms_limit=RMS_LIMIT_M),
    Row("radio-loss-60", "circle", radio_loss=0.60),
)


def judge_radio_loss(row: Row, summary: dict) -> dict:
    """A radio-loss row: the position RMS (if the row states a limit), no unplanned contact, a scored run."""
    links = summary.get("links") or {}
    up = links.get("radio_up") or {}
    lost = up.get("packets_lost", 0) / up["packets"] if up.get("packets") else None
    rms = summary.get("position_rms_m")
    checks = [{"criterion": "flew and scored", "measured": summary.get("failure") or "yes", "limit": "",
               "pass": summary.get("failure") is None}]
    if row.rms_limit is not None:
        checks.append({"criterion": "position_rms_m", "measured": rms, "limit": f"<= {row.rms_limit:g}",
                       "pass": rms is not None and rms <= row.rms_limit})
    contacts = summary.get("contacts")          # unplanned (ground/summary.py: only a landing is planned)
    checks.append({"criterion": "unplanned_contacts", "measured": contacts, "limit": "== 0", "pass": contacts == 0})
    return {"fault": f"--radio-loss {row.radio_loss:g}", "checks": checks, "pass": all(c["pass"] for c in checks),
            "measured": {"uplink_packets_lost_fraction": lost, "position_rms_m": rms,
                         "position_max_m": summary.get("position_max_m")}}


def run_row(row: Row, seed: int, out: Path) -> dict:
    summary = launch(row.scenario, seed, out=out / row.name, faults=row.faults, radio_loss=row.radio_loss, quiet=True)
    verdicts = summary.get("faults") or [judge_radio_loss(row, summary)]
    return {"row": row.name, "scenario": row.scenario, "verdicts": verdicts, "wall_s": summary.get("wall_s"),
            "pass": all(v["pass"] for v in verdicts)}


HEADLINE = ("motors_off_s", "max_tilt_deg", "touchdown_speed_m_s", "excursion_m", "altitude_loss_m",
            "radio_parse_errors", "missing_mocap", "rejected_mocap", "uplink_packets_lost_fraction", "position_rms_m",
            "log_gap_s")


def _cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return "-" if v is None else str(v).replace("|", "/")


def table(results: list[dict]) -> str:
    """The results as markdown: the criteria table, then the headline numbers per fault."""
    lines = ["| scenario | fault | criterion | measured | limit | pass |", "| --- | --- | --- | --- | --- | --- |"]
    for r in results:
        for v in r["verdicts"]:
            for c in v["checks"]:
                lines.append(f"| {r['scenario']} | {v['fault']} | {c['criterion']} | {_cell(c['measured'])} | "
                             f"{c['limit']} | {'pass' if c['pass'] else 'FAIL'} |")
    lines += ["", "| fault | " + " | ".join(HEADLINE) + " |", "| --- " * (len(HEADLINE) + 1) + "|"]
    for r in results:
        for v in r["verdicts"]:
            lines.append(f"| {v['fault']} | " + " | ".join(_cell(v["measured"].get(k)) for k in HEADLINE) + " |")
    passed = sum(r["pass"] for r in results)
    return "\n".join(lines + ["", f"{passed} of {len(results)} rows pass."]) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ground.fault_matrix", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("runs/faults"))
    ap.add_argument("--only", nargs="*", choices=[r.name for r in MATRIX], help="these rows only")
    args = ap.parse_args(argv)
    rows = [r for r in MATRIX if not args.only or r.name in args.only]
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    try:
        with sigterm_as_interrupt():          # each run's programs stopped on SIGTERM as on Ctrl-C
            for row in rows:
                print(f"== {row.name}: {row.scenario} {' '.join(row.faults)}"
                      f"{f' --radio-loss {row.radio_loss:g}' if row.radio_loss is not None else ''}", flush=True)
                results.append(run_row(row, args.seed, args.out))
                print(f"   {'pass' if results[-1]['pass'] else 'FAIL'}", flush=True)
    except KeyboardInterrupt:
        return 130
    (args.out / "results.json").write_text(json.dumps(results, indent=2, default=str))
    md = table(results)
    (args.out / "results.md").write_text(md)
    print(md)
    return 0 if all(r["pass"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
