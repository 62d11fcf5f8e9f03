"""Users file, scrypt hashes, logins: delays, lockout, no password in any log or output."""

import io
import logging
import stat

import pytest

from gluedose.cli.__main__ import main
from gluedose.errors import ConfigError
from gluedose.security import (
    DELAY_FIRST_S,
    DELAY_MAX_S,
    LOCK_AFTER,
    LOCK_S,
    ScryptHash,
    UserRecord,
    UserStore,
    _passwords,
    add_user,
    hash_password,
    load_users,
    remove_user,
    verify_password,
)

CHEAP = {"n": 16, "r": 1, "p": 1}  # tests only: the format and rules, not the cost
PW = "correct horse battery"


def store(**users):
    return UserStore([UserRecord(n, role, hash_password(pw, **CHEAP))
                      for n, (role, pw) in users.items()])


def test_hash_verifies_its_password_only_and_salts_differ():
    a, b = hash_password(PW, **CHEAP), hash_password(PW, **CHEAP)
    assert a != b  # per-user random salt
    assert verify_password(PW, ScryptHash.parse(a))
    assert not verify_password(PW + "x", ScryptHash.parse(a))
    assert not verify_password("", ScryptHash.parse(a))


def test_default_parameters_are_in_the_hash():
    h = ScryptHash.parse(hash_password(PW))
    assert (h.n, h.r, h.p) == (_passwords.SCRYPT_N, _passwords.SCRYPT_R, _passwords.SCRYPT_P)
    assert verify_password(PW, h)


@pytest.mark.parametrize("bad", ["", "1$2$3", "15$8$1$AAAAAAAAAAA=$" + "A" * 44,
                                 "16$8$1$not-base64!$AAAA", "16$x$1$AAAAAAAAAAA=$AAAA"])
def test_malformed_hash_is_refused(bad):
    with pytest.raises(ValueError, match=r"."):
        ScryptHash.parse(bad)


def test_file_round_trip_mode_0600_and_list_without_hashes(tmp_path, monkeypatch):
    monkeypatch.setattr(_passwords, "SCRYPT_N", 16)
    f = tmp_path / "users.toml"
    add_user(f, "alice", "operator", PW)
    add_user(f, "bob", "engineer", PW + "2")
    assert stat.S_IMODE(f.stat().st_mode) == 0o600
    s = load_users(f)
    assert s.users() == [("alice", "operator"), ("bob", "engineer")]
    assert "scrypt" not in repr(s.records())
    assert "$" not in repr(s.records())
    with pytest.raises(ConfigError, match="exists"):
        add_user(f, "alice", "viewer", PW)
    add_user(f, "alice", "viewer", PW + "3", replace=True)
    assert load_users(f).role("alice") == "viewer"
    remove_user(f, "bob")
    assert load_users(f).users() == [("alice", "viewer")]
    with pytest.raises(ConfigError, match="no user 'bob'"):
        remove_user(f, "bob")
    assert [p.name for p in tmp_path.iterdir()] == ["users.toml"]  # no temporary left


@pytest.mark.parametrize(("text", "match"), [
    ('[[user]]\nname = "a"\nrole = "operator"\n', "missing"),
    ('[[user]]\nname = "a"\nrole = "boss"\nscrypt = "16$1$1$AAAAAAAAAAA=$' + "A" * 44 + '"\n',
     "role"),
    ('[[user]]\nname = "a b"\nrole = "viewer"\nscrypt = "x"\n', "user name"),
    ('[[user]]\nname = "a"\nrole = "viewer"\nscrypt = "x"\n', "scrypt"),
    ('[server]\nx = 1\n', "unknown key"),
    ("[[user]\n", "users file"),
])
def test_bad_users_file_is_one_clear_error(tmp_path, text, match):
    f = tmp_path / "u.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_users(f)


def test_duplicate_user_is_refused(tmp_path):
    h = hash_password(PW, **CHEAP)
    f = tmp_path / "u.toml"
    f.write_text("".join(f'[[user]]\nname = "a"\nrole = "viewer"\nscrypt = "{h}"\n'
                         for _ in range(2)))
    with pytest.raises(ConfigError, match="defined twice"):
        load_users(f)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="users file"):
        load_users(tmp_path / "none.toml")


def test_login_ok_gives_the_role():
    r = store(alice=("operator", PW)).authenticate("alice", PW, "test", now=0.0)
    assert (r.ok, r.role, r.delay_s) == (True, "operator", 0.0)


def test_failed_logins_are_delayed_more_each_time_then_locked():
    s = store(alice=("operator", PW))
    delays = []
    for k in range(LOCK_AFTER):
        r = s.authenticate("alice", "wrong password", "test", now=float(k))
        assert not r.ok
        assert r.role == ""
        delays.append(r.delay_s)
    assert delays == [min(DELAY_FIRST_S * 2**k, DELAY_MAX_S) for k in range(LOCK_AFTER)]
    assert r.locked_until == pytest.approx(LOCK_AFTER - 1 + LOCK_S)
    # locked: even the right password is refused, until the lockout ends
    t_lock = LOCK_AFTER - 1.0
    assert not s.authenticate("alice", PW, "test", now=t_lock + LOCK_S - 0.01).ok
    assert s.authenticate("alice", PW, "test", now=t_lock + LOCK_S).ok


def test_a_success_resets_the_count():
    s = store(alice=("operator", PW))
    for k in range(LOCK_AFTER - 1):
        s.authenticate("alice", "wrong password", "test", now=float(k))
    assert s.authenticate("alice", PW, "test", now=10.0).ok
    r = s.authenticate("alice", "wrong password", "test", now=11.0)
    assert r.delay_s == DELAY_FIRST_S
    assert r.locked_until is None


def test_lockout_of_one_user_leaves_the_others_alone():
    s = store(alice=("operator", PW), bob=("viewer", PW))
    for k in range(LOCK_AFTER):
        s.authenticate("alice", "nope nope", "test", now=float(k))
    assert s.authenticate("bob", PW, "test", now=6.0).ok


def test_unknown_user_costs_one_derivation_of_the_same_cost_and_locks_the_same(monkeypatch):
    s = store(alice=("operator", PW))
    calls = []
    real = _passwords._derive
    monkeypatch.setattr(_passwords, "_derive", lambda pw, h: calls.append((h.n, h.r, h.p))
                        or real(pw, h))
    s.authenticate("alice", "wrong password", "test", now=0.0)
    s.authenticate("mallory", "wrong password", "test", now=0.0)
    assert calls == [(16, 1, 1), (16, 1, 1)]
    results = [s.authenticate("mallory", "x" * 9, "test", now=float(k)) for k in range(1, 5)]
    known = [s.authenticate("alice", "x" * 9, "test", now=float(k)) for k in range(1, 5)]
    assert [(r.ok, r.delay_s, r.locked_until) for r in results] == \
        [(r.ok, r.delay_s, r.locked_until) for r in known]


def test_no_password_in_the_log_and_unknown_names_not_logged(caplog):
    s = store(alice=("operator", PW))
    caplog.set_level(logging.DEBUG)
    for k in range(LOCK_AFTER + 1):
        s.authenticate("alice", "Tr0ub4dor&3", "opc.tcp 127.0.0.1:5", now=float(k))
    s.authenticate("hunter2-typed-in-name", "whatever", "opc.tcp 127.0.0.1:5", now=0.0)
    s.authenticate("alice", PW, "opc.tcp 127.0.0.1:5", now=1000.0)
    text = caplog.text
    assert "locked" in text
    assert "'alice'" in text
    for secret in ("Tr0ub4dor&3", PW, "whatever", "hunter2-typed-in-name"):
        assert secret not in text


def test_cli_add_list_remove_never_shows_the_password(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(_passwords, "SCRYPT_N", 16)
    f = str(tmp_path / "users.toml")
    monkeypatch.setattr("sys.stdin", io.StringIO(PW + "\n"))
    assert main(["users", "add", "alice", "--role", "operator", "--file", f]) == 0
    monkeypatch.setattr("sys.stdin", io.StringIO("short\n"))
    assert main(["users", "add", "bob", "--role", "viewer", "--file", f]) == 2
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    assert main(["users", "add", "bob", "--role", "viewer", "--file", f]) == 2
    monkeypatch.setattr("sys.stdin", io.StringIO(PW + "\n"))
    assert main(["users", "add", "carl", "--role", "boss", "--file", f]) == 2
    assert main(["users", "list", "--file", f]) == 0
    out = capsys.readouterr()
    assert out.out == "alice operator\n"
    assert PW not in out.out + out.err
    assert "short" not in out.out + out.err
    assert load_users(f).authenticate("alice", PW, "test", now=0.0).ok
    assert main(["users", "remove", "alice", "--file", f]) == 0
    assert main(["users", "remove", "alice", "--file", f]) == 2
    capsys.readouterr()
    assert main(["users", "list", "--file", f]) == 0
    assert capsys.readouterr().out == ""
