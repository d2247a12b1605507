"""A Dask scheduler is trusted with code, so the sweep says so and checks what comes back: tls:// with
a CA, a certificate and a key (a loopback cluster with a throwaway CA made here); a warning for plain
tcp:// to another host; every chunk validated (type, dtype, shape, finite, each joint's worst pose and
random ones recomputed locally), so a corrupted chunk is refused, never accepted."""

from __future__ import annotations

import datetime
import ipaddress
import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from arms import RR  # noqa: E402
from clusters import local_cluster  # noqa: E402
from eqcheck.analysis.sweep import check_remote_chunk, make_spec, sweep, tau_chunk  # noqa: E402
from eqcheck.cli.main import main  # noqa: E402
from eqcheck.cli.sweep import scheduler_security, scheduler_warning  # noqa: E402
from eqcheck.models.errors import InputError  # noqa: E402
from eqcheck.models.mjcf import load_arm  # noqa: E402


@pytest.fixture(scope="module")
def arm_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("arm") / "rr.toml"
    p.write_text(textwrap.dedent(RR))
    return p


def make_pki(d: Path) -> dict:
    """A throwaway CA and one certificate/key for 127.0.0.1 signed by it (PEM files in ``d``)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.timezone.utc)

    def name(cn):
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(name("eqcheck test CA")).issuer_name(name("eqcheck test CA"))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .sign(ca_key, hashes.SHA256()))
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(name("localhost")).issuer_name(ca.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                        x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    files = {"ca": d / "ca.pem", "cert": d / "node.pem", "key": d / "node.key"}
    files["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    files["cert"].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    files["key"].write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                               serialization.NoEncryption()))
    return {k: str(v) for k, v in files.items()}


def test_sweep_on_a_loopback_tls_cluster(arm_path, tmp_path, capsys):
    from distributed.security import Security

    pki = make_pki(tmp_path)
    node = Security(tls_ca_file=pki["ca"], tls_scheduler_cert=pki["cert"], tls_scheduler_key=pki["key"],
                    tls_worker_cert=pki["cert"], tls_worker_key=pki["key"], tls_client_cert=pki["cert"],
                    tls_client_key=pki["key"], require_encryption=True)
    with local_cluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tls://",
                       security=node) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")
        tls = ["--tls-ca-file", pki["ca"], "--tls-cert", pki["cert"], "--tls-key", pki["key"]]
        common = ["sweep", str(arm_path), "--grid", "j1=0:180:30deg", "--grid", "j2=-90:90:45deg", "--verify", "0",
                  "--chunk", "7", "--json"]
        assert main(common + ["-o", str(tmp_path / "tls"), "--scheduler", address] + tls) == 0
        cap = capsys.readouterr()
        assert "warning" not in cap.err, cap.err
        assert main(common + ["-o", str(tmp_path / "local")]) == 0
        remote, local = json.loads(cap.out), json.loads(capsys.readouterr().out)
        assert remote["scheduler"] == address and remote["npose"] == local["npose"] == 7 * 5
        assert remote["worst"] == local["worst"] and remote["worst"][0]["abs_tau"] > 0
        # negative controls: without the client certificate, or over plain tcp, the scheduler is not reached
        assert main(common + ["-o", str(tmp_path / "x"), "--scheduler", address, "--tls-ca-file", pki["ca"]]) == 2
        assert "a tls:// scheduler needs" in capsys.readouterr().err
        plain = address.replace("tls://", "tcp://")
        assert main(common + ["-o", str(tmp_path / "y"), "--scheduler", plain]) == 2
        assert "cannot reach the Dask scheduler" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


@pytest.mark.parametrize("address,risky", [
    ("tcp://10.1.2.3:8786", True), ("203.0.113.7:8786", True), ("tcp://scheduler.example:8786", True),
    ("tcp://127.0.0.1:8786", False), ("tcp://localhost:8786", False), ("tcp://[::1]:8786", False),
    ("tls://10.1.2.3:8786", False),
])
def test_warning_for_plain_tcp_to_another_host(address, risky):
    text = scheduler_warning(address)
    assert (text is not None) == risky
    if risky:
        assert "neither authenticated nor encrypted" in text and "tls://" in text


def test_tls_options_are_checked(tmp_path, capsys, arm_path):
    with pytest.raises(InputError, match="unsupported scheme 'ws'"):
        scheduler_security("ws://h:1", ca=None, cert=None, key=None)
    with pytest.raises(InputError, match="--tls-cert: needs a tls:// scheduler"):
        scheduler_security("tcp://h:1", ca=None, cert="c.pem", key=None)
    with pytest.raises(InputError, match="--tls-ca-file: .*not found"):
        scheduler_security("tls://h:1", ca=str(tmp_path / "none.pem"), cert=str(arm_path), key=str(arm_path))
    assert main(["sweep", str(arm_path), "-o", str(tmp_path / "o"), "--tls-key", "k.pem"]) == 2
    assert "needs --scheduler tls://" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    assert "TRUSTED" in capsys.readouterr().out


class PoisonedClient:
    """A real client whose tasks return ``poison(result, q)`` instead of the true chunk (what a
    worker under someone else's control could send)."""

    def __init__(self, client, poison):
        self.client, self.poison = client, poison

    def scatter(self, *a, **k):
        return self.client.scatter(*a, **k)

    def submit(self, fn, *args, **kw):
        return self.client.submit(_poisoned, self.poison, fn, *args, **kw)


def _poisoned(poison, fn, arm, q, *args):
    return poison(fn(arm, q, *args), q)


def _worst_looks_worse(t, q):
    t = t.copy()
    i = np.unravel_index(np.argmax(np.abs(t[..., 0])), t.shape[:2])
    t[i[0], i[1], 0] *= 1.01
    return t


def _one_pose_off(t, q):
    t = t.copy()
    t[len(t) // 2] += 1e-3 * np.max(np.abs(t))
    return t


POISONS = {
    "the worst pose 1 % worse": (_worst_looks_worse, "differ from this machine's"),
    "a list": (lambda t, q: t.tolist(), "as a list, not a numpy array"),
    "float32": (lambda t, q: t.astype(np.float32), "as float32"),
    "a pose missing": (lambda t, q: t[:-1], "not float64"),
    "a NaN": (lambda t, q: np.where(np.arange(t.size).reshape(t.shape) == 3, np.nan, t), "non-finite"),
    "a failing task": (lambda t, q: 1 / 0, "failed on the cluster: ZeroDivisionError"),
}


@pytest.fixture(scope="module")
def local_client():
    with local_cluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp://") as cluster, \
            distributed.Client(cluster) as client:
        yield client


@pytest.mark.parametrize("poison", list(POISONS))
def test_a_corrupted_chunk_is_refused(arm_path, local_client, poison):
    arm = load_arm(arm_path)
    spec = make_spec(arm, {"j1": (0.0, np.pi, np.pi / 18), "j2": (-np.pi / 2, np.pi / 2, np.pi / 18)})
    fn, needle = POISONS[poison]
    with pytest.raises(InputError, match=needle) as e:
        sweep(arm, spec, chunk=50, client=PoisonedClient(local_client, fn))
    assert str(e.value).startswith("--scheduler: ")
    # negative control: the same client, unpoisoned, gives the local result exactly
    honest = sweep(arm, spec, chunk=50, client=PoisonedClient(local_client, lambda t, q: t))
    assert np.array_equal(honest.tau, sweep(arm, spec, chunk=50).tau)


def test_spot_check_catches_a_changed_pose_when_it_is_drawn(arm_path):
    """check_remote_chunk itself: exact torques pass, a pose changed by 1e-3 of the scale fails when it is
    among the recomputed ones (always, for a chunk no larger than the spot check)."""
    arm = load_arm(arm_path)
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, size=(4, 2))
    args = ((), None, True, "kernel")
    t = tau_chunk(arm, q, *args)
    assert check_remote_chunk(arm, q, t, args) is t
    with pytest.raises(InputError, match="differ"):
        check_remote_chunk(arm, q, _one_pose_off(t, q), args)
