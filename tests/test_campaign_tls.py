"""Campaigns on a TLS-secured Dask cluster, set up as the README's "Campaigns on a cluster" says.

The README's openssl commands make a temporary CA and certificates, its environment variables
configure a real ``dask scheduler --protocol tls`` and ``dask worker`` (subprocesses on
loopback) and the ``omnifault`` CLI; the campaign's results file equals the local executor's.
Clients without the cluster's certificates are refused in one line, with nothing written.
Also: the loopback classification behind the plain-``tcp://`` warning, the connect timeout,
and that only the module-level task function and plain data are ever submitted.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from omnifault.campaign import campaign_from_dict, compare_results, read_results, run_campaign
from omnifault.campaign.cluster import SchedulerConnectionError, is_loopback_host, plaintext_risk
from omnifault.campaign.executors import DaskExecutor
from omnifault.campaign.worker import execute_task

README = Path(__file__).resolve().parents[1] / "README.md"
BIN = Path(sys.executable).parent
TINY = {
    "name": "tiny-tls",
    "scenario": "paper",
    "runs": 2,
    "seed": 11,
    "controllers": ["fault-aware", "oracle"],
    "set": {"duration": 3.0, "faults[0].time": 1.0},
    "vary": {"faults[0].wheel": {"choice": [1, 2, 3]}, "start": {"jitter": [0.05, 0.05, 0.1]}},
}
ROLES = ("scheduler", "worker", "client")


# --- what the README says ------------------------------------------------------------------


def _cluster_section() -> str:
    text = README.read_text()
    start = text.index("## Campaigns on a cluster\n")
    return text[start:text.index("\n## ", start + 1)]


def _bash_block(containing: str) -> str:
    """The one ```bash block of the section that contains ``containing``."""
    blocks = re.findall(r"```bash\n(.*?)```", _cluster_section(), flags=re.S)
    (block,) = [textwrap.dedent(b) for b in blocks if containing in b]
    return block


def readme_tls_env(cert_dir: Path) -> dict[str, dict[str, str]]:
    """The README's ``export`` lines for each role, with ``$HOME/.dask-tls`` -> ``cert_dir``.

    A setting naming a role (``__SCHEDULER__``, ``__WORKER__``, ``__CLIENT__``) goes to that
    role only; the others (CA file, require-encryption) to every role.
    """
    env: dict[str, dict[str, str]] = {r: {} for r in ROLES}
    lines = re.findall(r"^export (\w+)=(\S+)$", _bash_block("export DASK_"), flags=re.M)
    for name, value in lines:
        value = value.replace("$HOME/.dask-tls", str(cert_dir))
        roles = [r for r in ROLES if f"__{r.upper()}__" in name] or list(ROLES)
        for r in roles:
            env[r][name] = value
    return env


def make_certificates(cert_dir: Path) -> None:
    """Run the README's openssl commands in ``cert_dir``."""
    cert_dir.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["bash", "-euc", _bash_block("openssl req")], cwd=cert_dir,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for role in ("ca", *ROLES):
        assert (cert_dir / f"{role}.pem").is_file() and (cert_dir / f"{role}.key").is_file()


def test_readme_tls_settings_are_dask_settings(tmp_path):
    import dask.config
    import distributed  # noqa: F401 - registers the distributed.* defaults

    env = readme_tls_env(tmp_path)
    names = set().union(*env.values())
    assert len(names) == 8
    assert set(env["client"]) == {
        "DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION", "DASK_DISTRIBUTED__COMM__TLS__CA_FILE",
        "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT", "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY",
    }
    # every name is a key of distributed's own configuration (a typo would be silently ignored)
    parsed = dask.config.collect_env({n: "x" for n in names})["distributed"]["comm"]
    defaults = dask.config.get("distributed.comm")
    assert set(parsed) == {"require_encryption", "tls"}
    assert "require-encryption" in defaults
    for role, keys in parsed["tls"].items():
        ref = defaults["tls"][role.replace("_", "-")]
        if isinstance(keys, dict):
            assert set(keys) == {"cert", "key"} <= set(ref), role
    assert env["scheduler"]["DASK_DISTRIBUTED__COMM__TLS__SCHEDULER__KEY"] == str(
        tmp_path / "scheduler.key")
    # every file is in the certificates' directory the openssl block writes
    values = [v for e in env.values() for v in e.values()]
    assert all(v == "True" or v.startswith(f"{tmp_path}/") for v in values), values


# --- processes, stopped by their PID ------------------------------------------------------


def _base_env() -> dict[str, str]:
    """This environment without any Dask setting, so a test's TLS settings are the only ones."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    return env


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - a reused id owned by someone else
        return False
    return True


def _stop(proc: subprocess.Popen) -> None:
    """SIGTERM, then SIGKILL, to the process group ``proc`` leads (the nanny's worker too)."""
    for sig, grace_s in ((signal.SIGTERM, 20.0), (signal.SIGKILL, 10.0)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline:
            if proc.poll() is not None and not _group_alive(proc.pid):
                return
            time.sleep(0.1)
    raise AssertionError(f"process group {proc.pid} ({proc.args[:2]}) survived SIGKILL")


@contextlib.contextmanager
def _processes() -> Iterator[Callable[..., subprocess.Popen]]:
    """``start(cmd, env, log)``; every process started is stopped by its PID on the way out."""
    started: list[tuple[subprocess.Popen, object]] = []

    def start(cmd: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
        out = open(log, "wb")  # noqa: SIM115 - closed below
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env,
                                cwd=log.parent, start_new_session=True)
        started.append((proc, out))
        return proc

    try:
        yield start
    finally:
        errors = []
        for proc, _ in reversed(started):
            try:
                _stop(proc)
            except AssertionError as err:
                errors.append(str(err))
        for _, out in started:
            out.close()  # type: ignore[attr-defined]
        assert not errors, errors


def _wait_for_log(log: Path, pattern: str, proc: subprocess.Popen, timeout_s: float) -> str:
    """The first match of ``pattern`` in ``log`` (group 1 if any), polling; fails clearly."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = re.search(pattern, log.read_text(errors="replace"))
        if m:
            return m.group(1) if m.groups() else m.group(0)
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    tail = log.read_text(errors="replace")[-3000:]
    state = f"exited with {proc.returncode}" if proc.poll() is not None else "still running"
    pytest.fail(f"{proc.args[:2]} ({state}): no {pattern!r} in {log} after {timeout_s} s:\n{tail}")


@dataclass
class TlsCluster:
    address: str  # tls://127.0.0.1:PORT
    env: dict[str, dict[str, str]]  # role -> full environment
    root: Path
    worker_pgid: int


@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory) -> Iterator[TlsCluster]:
    root = tmp_path_factory.mktemp("tls")
    make_certificates(root / "certs")
    env = {role: {**_base_env(), **extra} for role, extra in
           readme_tls_env(root / "certs").items()}
    dask = str(BIN / "dask")
    with _processes() as start:
        # port 0: the scheduler picks a free port itself and logs it
        log = root / "scheduler.log"
        sched = start([dask, "scheduler", "--protocol", "tls", "--host", "127.0.0.1",
                       "--port", "0", "--dashboard-address", "127.0.0.1:0"],
                      env["scheduler"], log)
        address = _wait_for_log(log, r"Scheduler at:\s+(tls://127\.0\.0\.1:\d+)", sched, 60.0)
        log = root / "worker.log"
        worker = start([dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                        "--no-dashboard", "--local-directory", str(root / "worker")],
                       env["worker"], log)
        _wait_for_log(log, r"Registered to:\s+tls://", worker, 90.0)
        yield TlsCluster(address, env, root, worker.pid)


def _cli(*args: str, env: dict[str, str], timeout_s: float = 240.0):
    return subprocess.run([str(BIN / "omnifault"), *args], capture_output=True, text=True,
                          env=env, timeout=timeout_s)


def _spec(tmp_path: Path) -> Path:
    spec = tmp_path / "tiny-tls.yaml"
    spec.write_text(yaml.safe_dump(TINY, sort_keys=False))
    return spec


# --- the secure set-up works, and gives the local results ----------------------------------


def test_tls_campaign_gives_the_local_results_file(tls_cluster, tmp_path):
    spec = _spec(tmp_path)
    r = _cli("campaign", str(spec), "--out", str(tmp_path / "tls"), "--scheduler",
             tls_cluster.address, "--no-plots", "--no-progress", env=tls_cluster.env["client"])
    assert r.returncode == 0, r.stderr + r.stdout
    assert f"on Dask scheduler {tls_cluster.address}" in r.stdout
    assert "warning" not in r.stderr
    local = run_campaign(campaign_from_dict(TINY), tmp_path / "local", workers=0,
                         progress=False, figures=False)
    tls = read_results(tmp_path / "tls")
    assert len(tls) == 4 and (tls["status"] != "error").all(), tls["error"].tolist()
    assert compare_results(tls, read_results(tmp_path / "local")) == []
    assert compare_results(tls, local.results) == []
    # the rows ran in the TLS worker's process group, not in the client
    pids = {int(w.rsplit(":", 1)[1]) for w in tls["worker"]}
    assert all(os.getpgid(pid) == tls_cluster.worker_pgid for pid in pids), pids


# --- clients without the cluster's certificates are refused, in one line ------------------


@pytest.fixture(scope="module")
def other_ca_config(tls_cluster) -> Path:
    """A Dask config directory (``DASK_CONFIG``) holding certificates of another CA."""
    certs = tls_cluster.root / "other-certs"
    make_certificates(certs)
    conf = tls_cluster.root / "other-config"
    conf.mkdir()
    tls = {"ca-file": str(certs / "ca.pem"),
           "client": {"cert": str(certs / "client.pem"), "key": str(certs / "client.key")}}
    (conf / "distributed.yaml").write_text(yaml.safe_dump(
        {"distributed": {"comm": {"require-encryption": True, "tls": tls}}}))
    return conf


@pytest.mark.parametrize("case, expected", [
    ("tls address, no certificates", "has no TLS certificate"),
    ("tcp address to the TLS port", "only accepts TLS"),
    ("certificates of another CA", "do not accept each other's certificates"),
    ("tcp address, encryption required", "requires encryption"),
])
def test_a_client_without_the_certificates_is_refused_cleanly(
    tls_cluster, other_ca_config, tmp_path, case, expected
):
    tls_address = tls_cluster.address
    tcp_address = tls_address.replace("tls://", "tcp://")
    address, env = {
        "tls address, no certificates": (tls_address, _base_env()),
        "tcp address to the TLS port": (tcp_address, _base_env()),
        "certificates of another CA": (
            tls_address, {**_base_env(), "DASK_CONFIG": str(other_ca_config)}),
        "tcp address, encryption required": (tcp_address, tls_cluster.env["client"]),
    }[case]
    out = tmp_path / "refused"
    # a connect timeout far beyond the process timeout: a refusal must not wait for it
    r = _cli("campaign", str(_spec(tmp_path)), "--out", str(out), "--scheduler", address,
             "--connect-timeout", "600", "--no-progress", "--no-plots", env=env,
             timeout_s=120.0)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("error: TLS refused: ") and address in lines[0], lines[0]
    assert expected in lines[0] and "Traceback" not in r.stderr and r.stdout == ""
    assert not out.exists()  # nothing written: no directory, no campaign.json


# --- unreachable scheduler, plain tcp:// off this machine --------------------------------


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_an_unreachable_scheduler_fails_after_the_connect_timeout(tmp_path):
    address = f"tcp://127.0.0.1:{_closed_port()}"
    out = tmp_path / "unreachable"
    r = _cli("campaign", str(_spec(tmp_path)), "--out", str(out), "--scheduler", address,
             "--connect-timeout", "1", "--no-progress", env=_base_env(), timeout_s=120.0)
    assert r.returncode == 2, r.stdout + r.stderr
    (line,) = r.stderr.strip().splitlines()  # loopback: no warning
    assert line.startswith(f"error: cannot reach the Dask scheduler at {address} within 1 s "
                           "(--connect-timeout)"), line
    assert not out.exists()
    with pytest.raises(SchedulerConnectionError, match=re.escape(address)):
        run_campaign(campaign_from_dict(TINY), out, scheduler=address, connect_timeout_s=0.5,
                     progress=False)
    assert not out.exists()
    r = _cli("campaign", str(_spec(tmp_path)), "--out", str(out), "--scheduler", address,
             "--connect-timeout", "0", env=_base_env())
    assert r.returncode == 2 and "connect_timeout_s must be a number of seconds > 0" in r.stderr


def test_a_scheduler_without_workers_fails_before_writing(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        ex = DaskExecutor(address=address, workers_timeout_s=1.0)
        with pytest.raises(SchedulerConnectionError,
                           match=rf"no Dask worker joined Dask scheduler {address} within 1 s"):
            run_campaign(campaign_from_dict(TINY), tmp_path / "o", executor=ex, progress=False)
    assert ex._client is None and not (tmp_path / "o").exists()


def test_plain_tcp_off_this_machine_warns_once(tmp_path):
    address = "tcp://192.0.2.1:8786"  # TEST-NET-1: never a real host
    r = _cli("campaign", str(_spec(tmp_path)), "--out", str(tmp_path / "o"), "--scheduler",
             address, "--connect-timeout", "1", "--no-progress", env=_base_env(),
             timeout_s=120.0)
    assert r.returncode == 2, r.stdout + r.stderr
    warnings_ = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    assert warnings_ == [f"warning: {plaintext_risk(address)}"]
    assert 'README, "Campaigns on a cluster"' in warnings_[0]
    assert "Traceback" not in r.stderr and not (tmp_path / "o").exists()


@pytest.mark.parametrize("host, loopback", [
    ("127.0.0.1", True), ("127.3.2.1", True), ("::1", True), ("[::1]", True),
    ("::ffff:127.0.0.1", True), ("localhost", True), ("LocalHost", True),
    ("10.0.0.5", False), ("192.168.1.20", False), ("0.0.0.0", False), ("::", False),
    ("2001:db8::1", False), ("", False),
    ("loop-alias", True), ("scheduler.lan", False), ("mixed.lan", False), ("nowhere", False),
])
def test_loopback_classification(monkeypatch, host, loopback):
    names = {"loop-alias": ["127.0.1.1", "::1"], "scheduler.lan": ["10.1.2.3"],
             "mixed.lan": ["127.0.0.1", "192.168.0.7"]}

    def getaddrinfo(name, *args, **kwargs):
        if name not in names:
            raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")
        return [(socket.AF_INET6 if ":" in a else socket.AF_INET, socket.SOCK_STREAM, 6, "",
                 (a, 0)) for a in names[name]]

    monkeypatch.setattr(socket, "getaddrinfo", getaddrinfo)
    assert is_loopback_host(host) is loopback


def test_only_unencrypted_addresses_off_this_machine_are_a_risk():
    for address in ("tcp://10.0.0.5:8786", "TCP://scheduler.invalid:8786", "ws://10.0.0.5:80",
                    "tcp://0.0.0.0:8786", "tcp://[2001:db8::1]:8786"):
        risk = plaintext_risk(address)
        assert risk is not None and risk.startswith(f"{address} is neither encrypted"), address
        assert "run any code" in risk
    for address in ("tls://10.0.0.5:8786", "wss://10.0.0.5:443", "tcp://127.0.0.1:8786",
                    "tcp://localhost:8786", "tcp://[::1]:8786", "inproc://10.0.0.5/1/2"):
        assert plaintext_risk(address) is None, address


# --- only the task function and plain data are submitted -----------------------------------


SUBMITTING = ("submit", "map", "run", "run_on_scheduler", "register_plugin", "upload_file",
              "scatter", "compute", "persist", "get", "publish_dataset")


def test_only_the_task_function_and_plain_data_are_submitted(monkeypatch, tmp_path):
    import distributed

    calls: list[tuple[str, object, tuple, dict]] = []

    class RecordingClient(distributed.Client):
        pass

    def recorder(name: str):
        method = getattr(distributed.Client, name)

        def record(self, *args, **kwargs):
            if name in ("submit", "map"):
                calls.append((name, args[0], args[1:], kwargs))
            else:
                calls.append((name, None, args, kwargs))
            return method(self, *args, **kwargs)

        return record

    for name in SUBMITTING:
        setattr(RecordingClient, name, recorder(name))
    monkeypatch.setattr(distributed, "Client", RecordingClient)

    ex = DaskExecutor(local_workers=1, processes=False)  # the default (real) run function
    res = run_campaign(campaign_from_dict(TINY), tmp_path / "dask", executor=ex,
                       progress=False, figures=False)
    local = run_campaign(campaign_from_dict(TINY), tmp_path / "local", workers=0,
                         progress=False, figures=False)
    assert compare_results(res.results, local.results) == []
    assert len(calls) == 4 and {c[0] for c in calls} == {"submit"}
    seen = set()
    for _, fn, args, kwargs in calls:
        assert fn is execute_task
        task, run_fn = args
        assert run_fn is None and set(kwargs) == {"key", "pure"}
        assert type(task) is dict and set(task) == {"run", "controller", "seed", "scenario",
                                                    "path_points"}
        assert json.loads(json.dumps(task)) == task  # plain data only
        assert type(task["seed"]) is int and type(task["scenario"]) is dict
        seen.add((task["run"], task["controller"]))
    assert seen == {(r, c) for r in range(2) for c in TINY["controllers"]}
    # what came back is plain data too: the rows' metrics are JSON
    assert all(json.loads(m)["status"] for m in res.results["metrics_json"])
