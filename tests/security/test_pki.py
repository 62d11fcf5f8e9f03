"""The PKI folder: own certificate made once (key 0600, URI inside), trust by exact certificate."""

import stat

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from security_pki import make_client_cert

from gluedose.errors import ConfigError
from gluedose.runtime._server import Pki, cert_uris

URI = "urn:test-host:gluedose:runtime"


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    d = tmp_path_factory.mktemp("c")
    return {"a": make_client_cert(d, "a"), "b": make_client_cert(d, "b"),
            "old": make_client_cert(d, "old", days_from=-10, days_to=-1)}


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One PKI folder with its server certificate made (RSA keys take a while)."""
    folder = tmp_path_factory.mktemp("pki")
    der, pem = Pki(folder, URI).prepare(["test-host"])
    return folder, der, pem


def test_first_start_makes_the_certificate_with_the_uri_and_a_private_key(made):
    folder, der, _ = made
    cert = x509.load_der_x509_certificate(der)
    assert cert_uris(cert) == [URI]
    key = folder / "own" / "server_key.pem"
    assert stat.S_IMODE(key.stat().st_mode) == 0o600
    assert stat.S_IMODE((folder / "own").stat().st_mode) == 0o700
    assert (folder / "trusted").is_dir()
    assert (folder / "rejected").is_dir()
    assert cert.public_key().key_size == 2048


def test_next_start_keeps_the_same_certificate(made):
    folder, der, pem = made
    assert Pki(folder, URI).prepare(["test-host"]) == (der, pem)


def test_a_certificate_for_another_uri_is_refused(made):
    with pytest.raises(ConfigError, match="remove own/"):
        Pki(made[0], "urn:other:gluedose:runtime").prepare([])


def test_a_key_without_its_certificate_is_refused(tmp_path, made):
    (tmp_path / "own").mkdir()
    (tmp_path / "own" / "server_key.pem").write_bytes(made[2])
    with pytest.raises(ConfigError, match="not both"):
        Pki(tmp_path, URI).prepare([])


def test_a_key_of_another_certificate_is_refused(tmp_path, made, client):
    (tmp_path / "own").mkdir()
    (tmp_path / "own" / "server_cert.der").write_bytes(made[1])
    (tmp_path / "own" / "server_key.pem").write_bytes(client["a"][1].read_bytes())
    with pytest.raises(ConfigError, match="does not belong"):
        Pki(tmp_path, URI).prepare([])


def test_trust_is_the_exact_certificate_der_or_pem_and_reread(tmp_path, client):
    pki = Pki(tmp_path, URI)
    for d in (pki.trusted, pki.rejected):
        d.mkdir(parents=True)
    a, b = (client[k][0].read_bytes() for k in ("a", "b"))
    assert pki.check(a) == "BadCertificateUntrusted"
    assert [p.read_bytes() for p in pki.rejected.iterdir()] == [a]
    pem = x509.load_der_x509_certificate(a).public_bytes(serialization.Encoding.PEM)
    (pki.trusted / "a.pem").write_bytes(pem)  # trusted while running: no restart
    assert pki.check(a) == "Good"
    assert pki.check(b) == "BadCertificateUntrusted"
    (pki.trusted / "a.pem").unlink()
    assert pki.check(a) == "BadCertificateUntrusted"
    assert pki.check(b"not a certificate") == "BadCertificateInvalid"


def test_expired_trusted_certificate_refused(tmp_path, client):
    pki = Pki(tmp_path, URI)
    pki.trusted.mkdir(parents=True)
    pki.rejected.mkdir()
    (pki.trusted / "old.der").write_bytes(client["old"][0].read_bytes())
    assert pki.check(client["old"][0].read_bytes()) == "BadCertificateTimeInvalid"


def test_rejected_folder_is_bounded(tmp_path, client, monkeypatch):
    monkeypatch.setattr("gluedose.runtime._server.MAX_REJECTED", 1)
    pki = Pki(tmp_path, URI)
    pki.trusted.mkdir(parents=True)
    pki.rejected.mkdir()
    for k in ("a", "b"):
        assert pki.check(client[k][0].read_bytes()) == "BadCertificateUntrusted"
    assert len(list(pki.rejected.iterdir())) == 1
