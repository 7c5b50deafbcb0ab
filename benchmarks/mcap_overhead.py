"""What writing run.mcap adds to the wall time of a 60 s mission, and what the choice of
libraries costs per control period.

The same as ``omnifault bench mcap``.

The mission (:func:`missions.sixty_second_mission`: 600 steps, detector + NMPC, no figures) is
run by the package's :class:`omnifault.sim.Simulator`, interleaved ``--repeats`` times:

* ``plain``: no log;
* ``observer``: a :class:`omnifault.sim.RunRecorder` writes run.mcap during the run;
* ``write-after``: a plain run, then :func:`omnifault.sim.write_result` (its time is reported
  alone and as ``(run + write) / run``).

The overhead is the median of each variant over the median of ``plain``.

``--libraries`` also times, on the messages of that run, what each candidate costs per control
period (8 messages): CDR encoding with ``rosbags`` (``Typestore.serialize_cdr`` on its message
objects), with ``mcap-ros2-support`` (its encoders on dicts) and with the package's templates
(:meth:`omnifault.logs.RunLogger.log_batch` without the sinks), and the MCAP container written
from the encoded bytes by ``mcap``'s writer and by the Foxglove SDK's.

Usage::

    python benchmarks/mcap_overhead.py [--repeats 7] [--libraries]
        [--out benchmarks/results/mcap_overhead.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from missions import sixty_second_mission
from output import write_report

from omnifault.sim import RunRecorder, SimResult, Simulator, write_result

TARGET = 1.15  # at most 15 % more wall time
CONTROLLER = "fault-aware"


def _median(values: list[float]) -> float:
    return float(statistics.median(values))


def measure(repeats: int = 7) -> dict[str, Any]:
    """Build once, then ``repeats`` interleaved rounds of the three variants."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    sc = sixty_second_mission()
    sim = Simulator()
    times: dict[str, list[float]] = {"plain": [], "observer": [], "run before write": [],
                                     "write": []}  # fmt: skip
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        res = sim.run(sc, controller=CONTROLLER)  # the solver and the message definitions load
        write_result(res, path)
        for _ in range(repeats):
            t0 = time.perf_counter()
            sim.run(sc, controller=CONTROLLER)
            times["plain"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            sim.run(sc, controller=CONTROLLER, observers=[RunRecorder(path)])
            times["observer"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            res = sim.run(sc, controller=CONTROLLER)
            t1 = time.perf_counter()
            write_result(res, path)
            times["run before write"].append(t1 - t0)
            times["write"].append(time.perf_counter() - t1)
        size = path.stat().st_size
    plain = _median(times["plain"])
    after = [r + w for r, w in zip(times["run before write"], times["write"], strict=True)]
    return {
        "mission": sc.name, "controller": CONTROLLER, "steps": res.n_steps, "repeats": repeats,
        "times_s": times, "median_s": {k: _median(v) for k, v in times.items()},
        "ratio": {"observer": _median(times["observer"]) / plain,
                  "write-after": _median(after) / _median(times["run before write"])},
        "write_ms_per_step": _median(times["write"]) / res.n_steps * 1e3,
        "file_bytes": size, "target_ratio": TARGET,
        "load_average": [list(load0), list(os.getloadavg())],
    }  # fmt: skip


def _time_per_period(fn: Any, periods: int, repeats: int = 5) -> float:
    """Median wall time of ``fn()`` per control period [ms]."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return _median(out) / periods * 1e3


def _to_dict(msg: Any) -> Any:
    import numpy as np

    fields = getattr(msg, "__dataclass_fields__", None)
    if fields is not None:
        return {k: _to_dict(getattr(msg, k)) for k in fields if k != "__msgtype__"}
    if isinstance(msg, list):
        return [_to_dict(m) for m in msg]
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    return msg


def libraries(res: SimResult) -> dict[str, float]:
    """Per-period cost [ms] of the candidate encoders and MCAP writers on one run's messages."""
    import foxglove
    from foxglove.mcap import MCAPWriteOptions
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from mcap_ros2._dynamic import serialize_dynamic

    from omnifault.logs import TOPICS, RunLogger
    from omnifault.logs.schemas import message_definition, typestore
    from omnifault.sim.recording import result_batch, robot_scene

    store = typestore()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        write_result(res, path)
        with open(path, "rb") as f:
            raw = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]
        objects = [(t, store.deserialize_cdr(d, TOPICS[t])) for t, _, d in raw]
        dicts = [(t, _to_dict(o)) for t, o in objects]
        encoders = {t: serialize_dynamic(ty, message_definition(ty))[ty] for t, ty in
                    TOPICS.items()}  # fmt: skip
        n = res.n_steps
        scene = robot_scene(res.mission, res.hypotheses)

        def templates() -> None:
            ctx_logger = RunLogger(scene, mcap=Path(tmp) / "t.mcap")
            ctx_logger.log_batch(result_batch(res))
            ctx_logger.close()

        def mcap_writer() -> None:
            with open(Path(tmp) / "m.mcap", "wb") as f:
                w = Writer(f)
                w.start(profile="ros2", library="benchmark")
                ids = {t: w.register_channel(t, "cdr", w.register_schema(
                    ty, "ros2msg", message_definition(ty).encode())) for t, ty in TOPICS.items()}
                for t, ns, d in raw:
                    w.add_message(ids[t], log_time=ns, data=d, publish_time=ns)
                w.finish()

        def foxglove_writer() -> None:
            ctx = foxglove.Context()
            w = foxglove.open_mcap(Path(tmp) / "f.mcap", allow_overwrite=True, context=ctx,
                                   writer_options=MCAPWriteOptions(profile="ros2",
                                                                   compression_threads=0))
            chans = {t: foxglove.Channel(t, message_encoding="cdr", context=ctx,
                                         schema=foxglove.Schema(
                                             name=ty, encoding="ros2msg",
                                             data=message_definition(ty).encode()))
                     for t, ty in TOPICS.items()}  # fmt: skip
            logs = {t: c.base.log for t, c in chans.items()}
            for t, ns, d in raw:
                logs[t](d, ns, None)
            w.close()

        return {
            "encode rosbags serialize_cdr": _time_per_period(
                lambda: [store.serialize_cdr(o, TOPICS[t]) for t, o in objects], n),
            "encode mcap-ros2-support": _time_per_period(
                lambda: [encoders[t](d) for t, d in dicts], n),
            "write mcap Writer (zstd)": _time_per_period(mcap_writer, n),
            "write foxglove-sdk (zstd)": _time_per_period(foxglove_writer, n),
            "omnifault.logs templates + foxglove-sdk": _time_per_period(templates, n),
        }  # fmt: skip


def format_overhead(r: dict[str, Any]) -> str:
    m = r["median_s"]
    lines = [
        f"mission {r['mission']} ({r['steps']} steps, controller {r['controller']}), medians "
        f"over {r['repeats']} interleaved rounds:",
        f"  plain run            {m['plain']:.3f} s",
        f"  observer (RunRecorder during the run)  {m['observer']:.3f} s   "
        f"x{r['ratio']['observer']:.3f}",
        f"  write-after (write_result)  {m['write'] * 1e3:.1f} ms "
        f"({r['write_ms_per_step'] * 1e3:.0f} us/step)   x{r['ratio']['write-after']:.3f}",
        f"  run.mcap {r['file_bytes'] / 1e3:.0f} kB; target x{r['target_ratio']:.2f}: "
        + ("met" if max(r["ratio"].values()) <= r["target_ratio"] else "NOT met"),
        f"  load average {r['load_average'][0][0]:.2f} -> {r['load_average'][1][0]:.2f}",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="interleaved rounds")
    ap.add_argument("--libraries", action="store_true", help="also time the candidate libraries")
    ap.add_argument("--out", default="benchmarks/results/mcap_overhead.json")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    r = measure(args.repeats)
    print(format_overhead(r))
    if args.libraries:
        res = Simulator().run(sixty_second_mission(), controller=CONTROLLER)
        r["libraries_ms_per_period"] = libraries(res)
        print("per control period (8 messages):")
        for k, v in r["libraries_ms_per_period"].items():
            print(f"  {k:<42} {v * 1e3:7.0f} us")
    write_report(r, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
