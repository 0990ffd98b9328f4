"""Soak benchmark of the deployment runtime: the control loop against the stand-in robot for a long
run (default 1 hour), as real processes over iceoryx2.

``tgmp-state-publisher`` plays the robot (500 Hz states, 10 Hz flat elevation maps, the robot
side's command watchdog); ``tgmp-runtime run`` runs the bundled policy (``assets/sim2sim``) at its
50 Hz, standing then walking by itself (``gains.auto-walk``), and logs everything to MCAP. Every
``--sample-s`` the script records the runtime's resident memory and the log's size on disk; at the
end it stops both with SIGINT and reports, beside the 20 ms period of the loop:

- ticks, commands, deadline misses and the faults the runtime saw (its exit summary);
- tick p50 / p99 / max and per stage (the runtime's latency histograms);
- log messages and drops, file size, and that the reference ``mcap`` reader reads the file to its
  end (every message counted per topic);
- resident memory after warm-up and at the end, and its growth per hour (a least-squares slope
  over the samples after warm-up);
- the stand-in robot's report (commands received, watchdog trips).

Usage:
    cargo build --release -p tgmp-runtime --features ipc
    .venv/bin/python benchmarks/soak_runtime.py --bins target/release --duration 3600 --out soak/

A script, not a test: nothing is asserted. The figures land in ``OUT/soak.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import re
import signal
import subprocess
import time

import numpy as np
from mcap.reader import make_reader
from tgmp_train.sim2sim import services_toml

ROOT = pathlib.Path(__file__).resolve().parents[1]
BUNDLE = ROOT / "assets" / "sim2sim"
URDF = ROOT / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"
WARMUP_S = 60.0


def _config(out: pathlib.Path) -> pathlib.Path:
    """The bundled sim2sim config on services of this run, walking without an operator."""
    prefix = f"tgmp-soak/{os.getpid()}"
    config = out / "soak.toml"
    config.write_text(
        f'robot-urdf = "{URDF}"\npolicy = "{BUNDLE / "policy.onnx"}"\n'
        "[gains]\nstand-duration-s = 2.0\nauto-walk = true\n"
        f'[log]\npath = "{out / "soak.mcap"}"\n{services_toml(prefix)}'
    )
    return config


def _rss_mib(pid: int) -> float | None:
    """Resident memory of `pid`, MiB (None once it has exited)."""
    try:
        status = pathlib.Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return None
    match = re.search(r"^VmRSS:\s+(\d+) kB", status, re.MULTILINE)
    return int(match.group(1)) / 1024 if match else None


def _parse_runtime(stdout: str) -> dict:
    """The figures of `tgmp-runtime run`'s exit summary."""
    out: dict = {}
    inference = re.search(r"tgmp-runtime: inference (.+)", stdout)
    out["inference"] = inference.group(1).strip() if inference else None
    summary = re.search(
        r"(\d+) ticks, (\d+) commands, final mode (\w+), faults seen \[(.*?)\], (\d+) deadline misses, "
        r"max tick ([\d.]+) us",
        stdout,
    )
    if summary is None:
        raise RuntimeError(f"tgmp-runtime printed no exit summary:\n{stdout}")
    out["ticks"], out["commands"] = int(summary.group(1)), int(summary.group(2))
    out["final_mode"] = summary.group(3)
    out["faults_seen"] = [f for f in summary.group(4).split(", ") if f]
    out["deadline_misses"] = int(summary.group(5))
    out["max_tick_us"] = float(summary.group(6))
    stages = {}
    for m in re.finditer(r"^(\w+)\s+(\d+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)$", stdout, re.MULTILINE):
        stages[m.group(1)] = {
            "samples": int(m.group(2)),
            "p50_us": float(m.group(3)),
            "p99_us": float(m.group(4)),
            "max_us": float(m.group(5)),
        }
    out["stages"] = stages
    log = re.search(r"log (\d+) messages, (\d+) dropped", stdout)
    if log is not None:
        out["log_messages"], out["log_drops"] = int(log.group(1)), int(log.group(2))
    return out


def _read_log(path: pathlib.Path) -> dict[str, int]:
    """Messages per topic, read to the end by the reference reader."""
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def _robot(report: pathlib.Path) -> dict:
    """The stand-in robot's report: commands, watchdog trips and the gaps between commands."""
    r = json.loads(report.read_text())
    gaps = np.diff(np.asarray(r["receive_ns"], dtype=np.float64)) / 1e6
    return {
        "commands": r["commands"],
        "all_finite": r["all_finite"],
        "watchdog_trips": r["watchdog_trips"],
        "command_gap_ms": {
            "p50": float(np.percentile(gaps, 50)),
            "p99": float(np.percentile(gaps, 99)),
            "max": float(gaps.max()),
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--bins", type=pathlib.Path, default=ROOT / "target" / "release")
    parser.add_argument("--duration", type=float, default=3600.0, help="seconds of walking loop")
    parser.add_argument("--sample-s", type=float, default=10.0, help="memory and file-size sampling period")
    parser.add_argument("--out", type=pathlib.Path, required=True)
    args = parser.parse_args()
    for name in ("tgmp-runtime", "tgmp-state-publisher"):
        if not (args.bins / name).exists():
            parser.error(
                f"{args.bins / name} does not exist: cargo build --release -p tgmp-runtime --features ipc"
            )
    if args.duration <= WARMUP_S:
        parser.error(f"--duration must exceed the {WARMUP_S:.0f} s warm-up")
    args.out.mkdir(parents=True, exist_ok=True)
    config = _config(args.out)
    report = args.out / "robot.json"
    robot = subprocess.Popen(
        [
            args.bins / "tgmp-state-publisher",
            "--config",
            config,
            "--map-hz",
            "10",
            "--duration",
            str(args.duration + 30.0),
            "--report",
            report,
        ]
    )
    runtime = subprocess.Popen(
        [args.bins / "tgmp-runtime", "run", "-c", config],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    samples: list[tuple[float, float, int]] = []
    start = time.monotonic()
    log = args.out / "soak.mcap"
    try:
        while (t := time.monotonic() - start) < args.duration:
            if runtime.poll() is not None or robot.poll() is not None:
                raise RuntimeError("a process exited before the end of the soak")
            rss = _rss_mib(runtime.pid)
            if rss is not None:
                samples.append((t, rss, log.stat().st_size if log.exists() else 0))
            time.sleep(args.sample_s)
    finally:
        runtime.send_signal(signal.SIGINT)
        stdout, stderr = runtime.communicate(timeout=60)
        robot.send_signal(signal.SIGINT)
        robot.wait(timeout=60)
    figures = _parse_runtime(stdout)
    t, rss, size = (np.array(c, dtype=np.float64) for c in zip(*samples, strict=True))
    after = t >= WARMUP_S
    slope = float(np.polyfit(t[after], rss[after], 1)[0]) * 3600.0
    topics = _read_log(log)
    result = {
        "host": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "duration_s": args.duration,
        "period_ms": 20.0,
        "runtime": figures,
        "runtime_stderr": stderr.strip(),
        "robot": _robot(report),
        "memory_mib": {
            "after_warmup": float(rss[after][0]),
            "end": float(rss[-1]),
            "max": float(rss.max()),
            "growth_mib_per_hour": slope,
        },
        "log": {
            "bytes": log.stat().st_size,
            "mib_per_hour": float(size[-1]) / 2**20 * 3600.0 / float(t[-1]),
            "messages_read": sum(topics.values()),
            "topics": topics,
        },
    }
    (args.out / "soak.json").write_text(json.dumps(result, indent=2) + "\n")
    rt = figures
    tick = rt["stages"].get("tick", {})
    print(f"soak: {args.duration:.0f} s of the 50 Hz loop (period 20 ms) against tgmp-state-publisher")
    print(
        f"ticks {rt['ticks']}, commands {rt['commands']}, final mode {rt['final_mode']}, "
        f"faults {rt['faults_seen']}"
    )
    print(f"inference: {rt['inference']}")
    print(f"deadline misses {rt['deadline_misses']} (of {rt['ticks']} ticks)")
    print(
        f"tick p50 {tick.get('p50_us', float('nan')):.1f} us, p99 {tick.get('p99_us', float('nan')):.1f} us, "
        f"max {rt['max_tick_us']:.1f} us (period 20,000 us)"
    )
    print(
        f"log: {rt.get('log_messages')} messages, {rt.get('log_drops')} dropped, "
        f"{result['log']['bytes'] / 2**20:.1f} MiB ({result['log']['mib_per_hour']:.1f} MiB/h), "
        f"{result['log']['messages_read']} read back by the reference reader"
    )
    m = result["memory_mib"]
    print(
        f"memory: {m['after_warmup']:.1f} MiB after {WARMUP_S:.0f} s, {m['end']:.1f} MiB at the end, "
        f"growth {m['growth_mib_per_hour']:+.2f} MiB/h"
    )
    r = result["robot"]
    g = r["command_gap_ms"]
    print(
        f"robot side: {r['commands']} commands, gaps p50 {g['p50']:.2f} ms, p99 {g['p99']:.2f} ms, "
        f"max {g['max']:.2f} ms; watchdog trips {r['watchdog_trips']}"
    )
    print(f"figures: {args.out / 'soak.json'}")


if __name__ == "__main__":
    main()
