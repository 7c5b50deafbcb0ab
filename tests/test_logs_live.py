"""The live view: a WebSocket client on loopback is advertised every topic and receives the
run's messages, paced to the speed; the command line's --live, --mcap and their errors."""

from __future__ import annotations

import json
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from _logs import read_with_mcap, short_mission
from typer.testing import CliRunner

from omnifault.cli import app
from omnifault.logs import TOPICS, LiveServer, RunLogger
from omnifault.logs.layout import LAYOUT_FILE, foxglove_layout, probability_path
from omnifault.logs.schemas import message_definition, typestore
from omnifault.sim import Simulator
from omnifault.sim.recording import result_batch, robot_scene

SUBPROTOCOL = "foxglove.sdk.v1"
runner = CliRunner()


class Client:
    """A Foxglove WebSocket client: subscribes to every advertised channel and keeps what
    arrives (bounded in time)."""

    def __init__(self, port: int, timeout_s: float = 60.0) -> None:
        self.port, self.timeout_s = port, timeout_s
        self.server_info: dict[str, Any] = {}
        self.channels: dict[int, dict[str, Any]] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {}
        self.times: list[int] = []
        self.subscribed = threading.Event()
        self.error: BaseException | None = None

    def run(self, expect: int | None = None) -> None:
        try:
            self._run(expect)
        except BaseException as err:  # noqa: BLE001 - reported by the test
            self.error = err
            self.subscribed.set()

    def _connect(self) -> Any:
        from websockets.sync.client import connect

        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                return connect(f"ws://127.0.0.1:{self.port}", subprotocols=[SUBPROTOCOL],
                               open_timeout=2)  # fmt: skip
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def _run(self, expect: int | None) -> None:
        deadline = time.monotonic() + self.timeout_s
        with self._connect() as ws:
            while time.monotonic() < deadline:
                try:
                    frame = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
                except TimeoutError:
                    break
                except Exception:  # the server went away: the run is over
                    break
                if isinstance(frame, str):
                    self._control(ws, json.loads(frame))
                elif frame[0] == 1:
                    sub, t = struct.unpack_from("<IQ", frame, 1)
                    topic = self.channels[sub]["topic"]
                    self.messages.setdefault(topic, []).append((t, bytes(frame[13:])))
                    if expect and all(len(self.messages.get(c["topic"], [])) >= expect
                                      for c in self.channels.values()):  # fmt: skip
                        break
                elif frame[0] == 2:
                    self.times.append(struct.unpack_from("<Q", frame, 1)[0])

    def _control(self, ws: Any, msg: dict[str, Any]) -> None:
        if msg["op"] == "serverInfo":
            self.server_info = msg
        elif msg["op"] == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["id"]] = ch  # subscription id = channel id
            # subscribe once every topic is advertised, as a viewer does: a subscription sent
            # within microseconds of a channel's advertisement can reach the server before it
            # has registered the channel ("subscribe to unknown channel"), and is dropped
            if len(self.channels) >= len(TOPICS) and not self.subscribed.is_set():
                subs = [{"id": i, "channelId": i} for i in self.channels]
                ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                self.subscribed.set()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def result():
    return Simulator().run(short_mission(duration=4.0,
                                         faults=[{"wheel": 1, "time": 1.0, "kind": "locked"}]))


def test_a_client_is_advertised_every_topic_and_receives_the_run_paced(result) -> None:
    speed = 8.0
    with LiveServer(port=0, speed=speed) as server:
        logger = RunLogger(robot_scene(result.mission, result.hypotheses), live=server)
        client = Client(server.port, timeout_s=30)
        thread = threading.Thread(target=client.run, args=(result.n_steps,))
        thread.start()
        assert client.subscribed.wait(30) and client.error is None
        time.sleep(0.3)  # the subscription reaches the server
        t0 = time.perf_counter()
        logger.log_batch(result_batch(result))
        elapsed = time.perf_counter() - t0
        thread.join(30)
        logger.close()
    assert client.error is None
    assert "time" in client.server_info["capabilities"]
    advertised = {c["topic"]: c for c in client.channels.values()}
    assert set(advertised) == set(TOPICS)
    for topic, ch in advertised.items():
        assert (ch["encoding"], ch["schemaEncoding"]) == ("cdr", "ros2msg")
        assert ch["schemaName"] == TOPICS[topic]
        assert ch["schema"] == message_definition(TOPICS[topic])
    t_ns = [round(t * 1e9) for t in result.t]
    store = typestore()
    for topic, msgs in client.messages.items():
        assert [t for t, _ in msgs] == t_ns, topic
        store.deserialize_cdr(msgs[-1][1], TOPICS[topic])
    assert client.times[-1] == t_ns[-1] and client.times == sorted(client.times)
    # paced: the run's span at 8x, give or take the scheduler
    span = (result.t[-1] - result.t[0]) / speed
    assert span - 0.05 <= elapsed <= span + 2.0


def _scenario_file(tmp_path: Path, duration: float) -> Path:
    sc = short_mission("fault-before-obstacle", duration=duration)
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(sc.model_dump(mode="json"), sort_keys=False))
    return path


def test_cli_live_serves_the_topics_on_loopback(tmp_path: Path) -> None:
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    exe = str(Path(sys.executable).parent / "omnifault")
    proc = subprocess.Popen(
        [exe, "run", str(_scenario_file(tmp_path, 8.0)), "--live", "--port", str(port),
         "--speed", "4", "--no-plots"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        client = Client(port, timeout_s=90)
        client.run()
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert client.error is None, client.error
    assert f"live view: ws://127.0.0.1:{port}" in out
    assert {c["topic"] for c in client.channels.values()} == set(TOPICS)
    assert set(client.messages) == set(TOPICS)
    tf = [t for t, _ in client.messages["/tf"]]
    assert len(tf) > 10 and tf == sorted(tf)


def test_cli_live_on_a_port_in_use_is_a_one_line_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        res = runner.invoke(app, ["run", "healthy", "--live", "--port", str(port)])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and f"127.0.0.1:{port}" in lines[0] and "in use" in lines[0]


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["--live", "--port", "0"], "--port: port must be an integer in 1..65535"),
        (["--live", "--port", "70000"], "--port"),
        (["--live", "--speed", "0"], "--speed: speed must be a finite number > 0"),
        (["--live", "--speed", "-2"], "--speed"),
        (["--mcap"], "--mcap writes run.mcap into the output directory: give --out DIR"),
    ],
)
def test_cli_log_options_are_checked(args: list[str], msg: str) -> None:
    res = runner.invoke(app, ["run", "healthy", *args])
    assert res.exit_code == 2 and msg in res.output


def test_cli_mcap_writes_the_run_and_its_layout(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = runner.invoke(app, ["run", str(_scenario_file(tmp_path, 5.0)), "--out", str(out),
                              "--no-plots", "--mcap"])
    assert res.exit_code == 0, res.output
    msgs, meta = read_with_mcap(out / "run.mcap")
    rows = (out / "trajectory.csv").read_text().count("\n") - 1
    assert {t: len(m) for t, m in msgs.items()} == {t: rows for t in TOPICS}
    assert json.loads(meta["omnifault.end"]["metrics"]) == json.loads(
        (out / "metrics.json").read_text())
    layout = (out / "foxglove_layout.json").read_text()
    keys = {kv.key for kv in msgs["/diagnostics"][0][1].status[0].values}
    for key in (k for k in keys if k.startswith("p_")):
        assert json.dumps(f'{{key=="{key}"}}')[1:-1] in layout


def test_campaign_replay_mcap_writes_run_mcap_beside_its_metrics(tmp_path: Path) -> None:
    spec = tmp_path / "tiny.yaml"
    spec.write_text(yaml.safe_dump({
        "name": "tiny", "scenario": "paper", "runs": 2, "seed": 7, "controllers": ["oracle"],
        "set": {"duration": 3.0, "faults[0].time": 1.0},
    }, sort_keys=False))  # fmt: skip
    out = tmp_path / "replay"
    res = runner.invoke(app, ["campaign", str(spec), "--replay", "1:oracle", "--out", str(out),
                              "--mcap", "--no-plots"])
    assert res.exit_code == 0, res.output
    msgs, _ = read_with_mcap(out / "run.mcap")
    rows = (out / "trajectory.csv").read_text().count("\n") - 1
    assert (out / "metrics.json").is_file() and len(msgs["/odom"]) == rows > 0


def test_shipped_layout_is_the_generated_one() -> None:
    assert json.loads(LAYOUT_FILE.read_text()) == foxglove_layout()
    text = LAYOUT_FILE.read_text()
    for h in ("healthy", "wheel 1 failed", "wheel 3 failed"):
        assert json.dumps(probability_path(h))[1:-1] in text
    panels = json.dumps(foxglove_layout())
    for topic in ("/markers", "/plan", "/odom", "/wheels/command.velocity[2]",
                  "/wheels/state.velocity[0]"):
        assert topic in panels
