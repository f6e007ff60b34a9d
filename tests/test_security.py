"""Transport security end to end against real server processes: TLS, mutual TLS and bearer
tokens, each accepted and refused, the token file reloaded on SIGHUP, the refusals counted in
the metrics, and the files checked at start. Certificates are made here with ``openssl``, in a
temporary folder, for each run."""

from __future__ import annotations

import re
import shutil
import subprocess
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import grpc
import pytest

from graspd import Client, GraspdError
from graspd.cli import main as graspctl
from graspd.client import ClientOptions
from graspd.process import ServerProcess, default_binary

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None,
                                reason="the test certificates are made with openssl")

METHOD = "graspd.v1.GraspPlanner/ListRobots"


def _metric(url: str, name: str, **labels: str) -> float:
    text = urllib.request.urlopen(url, timeout=5).read().decode()
    for line in text.splitlines():
        head, _, value = line.rpartition(" ")
        metric, _, label_text = head.partition("{")
        if metric != name:
            continue
        found = dict(re.findall(r'(\w+)="([^"]*)"', label_text))
        if all(found.get(k) == v for k, v in labels.items()):
            return float(value)
    return 0.0


def _eventually(check: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(0.05)
    return check()


# --- certificates ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Pair:
    cert: Path
    key: Path


@dataclass(frozen=True)
class Pki:
    ca: Path
    """The CA that signs the server's and the client's certificates."""
    other_ca: Path
    """An unrelated CA, with a client certificate of its own."""
    server: Pair
    client: Pair
    stranger: Pair


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


def _key_and_csr(folder: Path, name: str, subject: str) -> None:
    _openssl("req", "-new", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
             "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", subject,
             cwd=folder)


def _ca(folder: Path, name: str) -> Pair:
    _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
             "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "2",
             "-subj", f"/CN={name}", "-addext", "basicConstraints=critical,CA:TRUE",
             "-addext", "keyUsage=critical,keyCertSign,cRLSign", cwd=folder)
    return Pair(folder / f"{name}.pem", folder / f"{name}.key")


def _leaf(folder: Path, ca: Pair, name: str, extensions: str) -> Pair:
    _key_and_csr(folder, name, f"/CN={name}")
    (folder / f"{name}.ext").write_text(extensions)
    _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", str(ca.cert), "-CAkey", str(ca.key),
             "-set_serial", str(time.time_ns()), "-days", "2", "-extfile", f"{name}.ext",
             "-out", f"{name}.pem", cwd=folder)
    return Pair(folder / f"{name}.pem", folder / f"{name}.key")


SERVER_EXT = ("basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature\n"
              "extendedKeyUsage=serverAuth\nsubjectAltName=DNS:localhost,IP:127.0.0.1\n")
CLIENT_EXT = ("basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature\n"
              "extendedKeyUsage=clientAuth\n")


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Pki:
    folder = tmp_path_factory.mktemp("pki")
    ca = _ca(folder, "graspd-test-ca")
    other = _ca(folder, "other-ca")
    return Pki(
        ca=ca.cert, other_ca=other.cert,
        server=_leaf(folder, ca, "server", SERVER_EXT),
        client=_leaf(folder, ca, "robot-cell-1", CLIENT_EXT),
        stranger=_leaf(folder, other, "stranger", CLIENT_EXT),
    )


def _tls_args(pki: Pki) -> list[str]:
    return ["--tls-cert", str(pki.server.cert), "--tls-key", str(pki.server.key)]


# --- TLS -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tls_server(pki: Pki) -> Iterator[ServerProcess]:
    with ServerProcess(args=_tls_args(pki), client_options={"tls_ca": pki.ca}) as process:
        yield process


def test_tls_client_trusting_the_ca_is_served(tls_server: ServerProcess) -> None:
    with tls_server.client(timeout=10) as client:
        assert client.health() == "SERVING"
        assert any(robot.name == "panda" for robot in client.list_robots())


def test_tls_accepts_the_ca_as_bytes_and_the_name_override(
        tls_server: ServerProcess, pki: Pki) -> None:
    with tls_server.client(tls_ca=pki.ca.read_bytes(), tls_server_name="localhost",
                           timeout=10) as client:
        assert client.list_robots()


def test_plaintext_client_of_a_tls_server_fails(tls_server: ServerProcess) -> None:
    with Client(tls_server.address, timeout=5) as client, pytest.raises(GraspdError) as error:
        client.list_robots()
    assert error.value.code == grpc.StatusCode.UNAVAILABLE


def test_tls_client_trusting_another_ca_fails(tls_server: ServerProcess, pki: Pki) -> None:
    with Client(tls_server.address, tls_ca=pki.other_ca, timeout=5) as client, \
            pytest.raises(GraspdError) as error:
        client.list_robots()
    assert error.value.code == grpc.StatusCode.UNAVAILABLE


def test_health_subcommand_over_tls(tls_server: ServerProcess, pki: Pki) -> None:
    address = f"https://{tls_server.address}"
    ok = subprocess.run([str(default_binary()), "health", "--address", address,
                         "--tls-ca", str(pki.ca)], capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.strip() == "SERVING"
    wrong = subprocess.run([str(default_binary()), "health", "--address", address,
                            "--tls-ca", str(pki.other_ca), "--timeout-secs", "2"],
                           capture_output=True, text=True, check=False)
    assert wrong.returncode != 0


# --- mutual TLS, with tokens -----------------------------------------------------------------


@pytest.fixture(scope="module")
def mtls_server(pki: Pki, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    tokens = tmp_path_factory.mktemp("mtls") / "tokens"
    tokens.write_text("cell-1-token\n")
    args = [*_tls_args(pki), "--tls-client-ca", str(pki.ca), "--tokens-file", str(tokens)]
    options: ClientOptions = {"tls_ca": pki.ca, "tls_cert": pki.client.cert,
                              "tls_key": pki.client.key}
    with ServerProcess(args=args, client_options=options) as process:
        yield process


def test_mtls_client_with_the_right_certificate_and_token_is_served(
        mtls_server: ServerProcess) -> None:
    with mtls_server.client(token="cell-1-token", timeout=10) as client:
        assert client.list_robots()
    # The certificate alone is not enough when the server also asks for a token.
    with mtls_server.client(timeout=10) as client, pytest.raises(GraspdError) as error:
        client.list_robots()
    assert error.value.code == grpc.StatusCode.UNAUTHENTICATED


def test_mtls_client_without_a_certificate_is_refused(
        mtls_server: ServerProcess, pki: Pki) -> None:
    with Client(mtls_server.address, tls_ca=pki.ca, token="cell-1-token", timeout=5) as client, \
            pytest.raises(GraspdError) as error:
        client.health()
    assert error.value.code == grpc.StatusCode.UNAVAILABLE


def test_mtls_client_with_a_certificate_of_another_ca_is_refused(
        mtls_server: ServerProcess, pki: Pki) -> None:
    with Client(mtls_server.address, tls_ca=pki.ca, tls_cert=pki.stranger.cert,
                tls_key=pki.stranger.key, token="cell-1-token", timeout=5) as client, \
            pytest.raises(GraspdError) as error:
        client.health()
    assert error.value.code == grpc.StatusCode.UNAVAILABLE


def test_graspctl_over_mtls_with_a_token(
        mtls_server: ServerProcess, pki: Pki, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    tls = ["--address", mtls_server.address, "--tls-ca", str(pki.ca),
           "--tls-cert", str(pki.client.cert), "--tls-key", str(pki.client.key)]
    assert graspctl([*tls, "--token", "cell-1-token", "robots", "--json"]) == 0
    assert "panda" in capsys.readouterr().out
    assert graspctl([*tls, "robots"]) == 2
    assert "UNAUTHENTICATED" in capsys.readouterr().err
    monkeypatch.setenv("GRASPD_TOKEN", "cell-1-token")
    assert graspctl([*tls, "robots"]) == 0
    with pytest.raises(SystemExit) as usage:
        graspctl(["--address", mtls_server.address, "--tls-cert", str(pki.client.cert),
                  "robots"])
    assert usage.value.code == 2
    assert "--tls-key" in capsys.readouterr().err


def test_health_subcommand_over_mtls(mtls_server: ServerProcess, pki: Pki) -> None:
    command = [str(default_binary()), "health", "--address", f"https://{mtls_server.address}",
               "--tls-ca", str(pki.ca), "--timeout-secs", "3"]
    ok = subprocess.run([*command, "--tls-cert", str(pki.client.cert),
                         "--tls-key", str(pki.client.key)],
                        capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stderr
    refused = subprocess.run(command, capture_output=True, text=True, check=False)
    assert refused.returncode != 0


# --- bearer tokens ---------------------------------------------------------------------------


@pytest.fixture
def tokens_file(tmp_path: Path) -> Path:
    path = tmp_path / "tokens"
    path.write_text("# robot cells\nalpha-token\n\n  beta-token  \n")
    return path


@pytest.fixture
def token_server(tokens_file: Path) -> Iterator[ServerProcess]:
    with ServerProcess(args=["--tokens-file", str(tokens_file)]) as process:
        yield process


def _code(server: ServerProcess, token: str | None) -> grpc.StatusCode:
    with server.client(token=token, timeout=10) as client:
        try:
            client.list_robots()
        except GraspdError as error:
            return error.code
    return grpc.StatusCode.OK


def test_each_token_is_accepted(token_server: ServerProcess) -> None:
    assert _code(token_server, "alpha-token") == grpc.StatusCode.OK
    assert _code(token_server, "beta-token") == grpc.StatusCode.OK


def test_missing_or_unknown_token_is_unauthenticated(token_server: ServerProcess) -> None:
    with token_server.client(timeout=10) as client, pytest.raises(GraspdError) as missing:
        client.list_robots()
    assert missing.value.code == grpc.StatusCode.UNAUTHENTICATED
    assert "missing bearer token" in missing.value.details
    with token_server.client(token="alpha-tokeN", timeout=10) as client, \
            pytest.raises(GraspdError) as unknown:
        client.list_robots()
    assert unknown.value.code == grpc.StatusCode.UNAUTHENTICATED
    assert unknown.value.details == "unknown token"
    assert "alpha-tokeN" not in token_server.log()


def test_streams_need_a_token_too(token_server: ServerProcess) -> None:
    with token_server.client(timeout=10) as client, \
            client.policy_session("no-such-model") as session, \
            pytest.raises(GraspdError) as error:
        session.step([0.0])
    assert error.value.code == grpc.StatusCode.UNAUTHENTICATED


def test_health_and_reflection_need_no_token(token_server: ServerProcess) -> None:
    with token_server.client(timeout=10) as client:
        assert client.health() == "SERVING"
        assert "graspd.v1.GraspPlanner" in client.services()


def test_refusals_are_counted(token_server: ServerProcess) -> None:
    url = token_server.metrics_url
    for token in (None, None, "wrong"):
        assert _code(token_server, token) == grpc.StatusCode.UNAUTHENTICATED
    assert _metric(url, "graspd_rpc_unauthenticated_total", method=METHOD, reason="missing") == 2
    assert _metric(url, "graspd_rpc_unauthenticated_total", method=METHOD, reason="unknown") == 1
    assert _metric(url, "graspd_rpc_requests_total", method=METHOD,
                   code="UNAUTHENTICATED") == 3
    assert _code(token_server, "alpha-token") == grpc.StatusCode.OK
    assert _metric(url, "graspd_rpc_requests_total", method=METHOD, code="OK") == 1
    assert _metric(url, "graspd_auth_tokens") == 2


def test_sighup_reloads_the_tokens(token_server: ServerProcess, tokens_file: Path) -> None:
    tokens_file.write_text("gamma-token\n")
    token_server.hangup()
    assert _eventually(lambda: _code(token_server, "alpha-token")
                       == grpc.StatusCode.UNAUTHENTICATED)
    assert _code(token_server, "beta-token") == grpc.StatusCode.UNAUTHENTICATED
    assert _code(token_server, "gamma-token") == grpc.StatusCode.OK
    assert "tokens reloaded" in token_server.log()


def test_a_broken_token_file_on_sighup_keeps_the_tokens(
        token_server: ServerProcess, tokens_file: Path) -> None:
    url = token_server.metrics_url
    tokens_file.write_text("delta-token\nnot a token\n")
    token_server.hangup()
    assert _eventually(lambda: _metric(url, "graspd_auth_token_reloads_total",
                                       result="error") == 1)
    assert _code(token_server, "alpha-token") == grpc.StatusCode.OK
    assert _code(token_server, "delta-token") == grpc.StatusCode.UNAUTHENTICATED
    log = token_server.log()
    assert "line 2" in log and "not a token" not in log
    tokens_file.unlink()
    token_server.hangup()
    assert _eventually(lambda: _metric(url, "graspd_auth_token_reloads_total",
                                       result="error") == 2)
    assert _code(token_server, "beta-token") == grpc.StatusCode.OK


def test_an_empty_token_file_refuses_all_but_health(tmp_path: Path) -> None:
    path = tmp_path / "tokens"
    path.write_text("# no client yet\n")
    with ServerProcess(args=["--tokens-file", str(path)]) as server:
        assert _code(server, "anything") == grpc.StatusCode.UNAUTHENTICATED
        with server.client(timeout=10) as client:
            assert client.health() == "SERVING"


# --- configuration checked at start ----------------------------------------------------------


def _refused_start(args: list[str]) -> str:
    with pytest.raises(RuntimeError) as error:
        ServerProcess(args=args, startup_timeout=30).start()
    return str(error.value)


def test_unreadable_or_invalid_files_stop_the_server(tmp_path: Path, pki: Pki) -> None:
    absent = tmp_path / "absent.pem"
    log = _refused_start(["--tls-cert", str(absent), "--tls-key", str(pki.server.key)])
    assert "tls_cert" in log and str(absent) in log
    not_pem = tmp_path / "not.pem"
    not_pem.write_text("hello\n")
    log = _refused_start(["--tls-cert", str(pki.server.cert), "--tls-key", str(not_pem)])
    assert "tls_key" in log and str(not_pem) in log
    # A key that is not the certificate's.
    log = _refused_start(["--tls-cert", str(pki.server.cert), "--tls-key", str(pki.client.key)])
    assert "TLS" in log and str(pki.server.cert) in log
    log = _refused_start([*_tls_args(pki), "--tls-client-ca", str(not_pem)])
    assert "tls_client_ca" in log and str(not_pem) in log
    log = _refused_start(["--tls-cert", str(pki.server.cert)])
    assert "tls_key" in log
    tokens = tmp_path / "tokens"
    tokens.write_text("fine\nsecret with spaces\n")
    log = _refused_start(["--tokens-file", str(tokens)])
    assert str(tokens) in log and "line 2" in log and "secret" not in log
    log = _refused_start(["--tokens-file", str(tmp_path / "no-tokens")])
    assert "no-tokens" in log
