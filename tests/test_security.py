"""Operator token, mastership and audit log, below the API layer."""

import threading

import pytest

from app.security import (ANONYMOUS, AuditLog, Mastership, MastershipConflict, OperatorAuth,
                          UnsafeBinding, check_bind_policy, clean_client_id, is_loopback)


class FakeClock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def test_token_is_generated_and_checked():
    auth = OperatorAuth()
    assert auth.enabled and len(auth.token) >= 24
    assert auth.verify(f"Bearer {auth.token}")
    assert auth.verify(f"bearer {auth.token}")
    assert not auth.verify(None)
    assert not auth.verify("")
    assert not auth.verify(f"Basic {auth.token}")
    assert not auth.verify(f"Bearer {auth.token}x")
    assert not auth.verify("Bearer ")
    assert OperatorAuth().token != auth.token


def test_token_from_environment_and_url():
    auth = OperatorAuth("s3cret")
    assert auth.verify("Bearer s3cret") and not auth.verify("Bearer s3cre")
    assert auth.console_url("http://h:8000") == "http://h:8000/?token=s3cret"


def test_disabled_auth_accepts_everything():
    auth = OperatorAuth(enabled=False)
    assert auth.token is None
    assert auth.verify(None) and auth.verify("Bearer anything")


@pytest.mark.parametrize("host,loop", [("127.0.0.1", True), ("127.3.2.1", True), ("localhost", True),
                                       ("::1", True), ("[::1]", True), ("0.0.0.0", False),
                                       ("192.168.1.5", False), ("lab-console", False)])
def test_loopback_detection(host, loop):
    assert is_loopback(host) is loop


def test_no_auth_only_on_loopback_unless_forced():
    check_bind_policy("127.0.0.1", auth_enabled=False, allow_remote_no_auth=False)
    check_bind_policy("0.0.0.0", auth_enabled=True, allow_remote_no_auth=False)
    with pytest.raises(UnsafeBinding, match="0.0.0.0"):
        check_bind_policy("0.0.0.0", auth_enabled=False, allow_remote_no_auth=False)
    check_bind_policy("0.0.0.0", auth_enabled=False, allow_remote_no_auth=True)


def test_client_ids_are_cleaned():
    assert clean_client_id(None) == ANONYMOUS
    assert clean_client_id("") == ANONYMOUS
    assert clean_client_id("tab-1234") == "tab-1234"
    assert clean_client_id("<script>") == "script"
    assert len(clean_client_id("a" * 500)) == 64


def test_mastership_implicit_take_conflict_release_timeout():
    clock = FakeClock()
    m = Mastership(timeout_s=10.0, clock=clock)
    assert m.holder() is None
    assert m.require("alice") is True  # implicit take
    assert m.require("alice") is False  # already holds
    with pytest.raises(MastershipConflict, match="alice"):
        m.require("bob")
    clock.t += 9.0
    with pytest.raises(MastershipConflict):
        m.require("bob")
    m.require("alice")  # refreshes
    clock.t += 9.0
    with pytest.raises(MastershipConflict):
        m.require("bob")
    clock.t += 10.5  # alice quiet too long
    assert m.require("bob") is True
    assert m.holder().client_id == "bob"
    assert not m.release("alice")
    assert m.release("bob")
    assert m.holder() is None


def test_takeover_returns_previous_holder():
    m = Mastership(timeout_s=10.0, clock=FakeClock())
    m.require("alice")
    previous = m.takeover("bob")
    assert previous.client_id == "alice"
    assert m.holder().client_id == "bob"
    with pytest.raises(MastershipConflict):
        m.require("alice")


def test_mastership_is_exclusive_under_concurrency():
    m = Mastership(timeout_s=60.0)
    winners = []
    barrier = threading.Barrier(8)

    def contend(name):
        barrier.wait()
        try:
            if m.require(name):
                winners.append(name)
        except MastershipConflict:
            pass

    threads = [threading.Thread(target=contend, args=(f"c{i}",)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(winners) == 1 and m.holder().client_id == winners[0]


def test_audit_log_records_and_survives_reopen(tmp_path):
    path = tmp_path / "wingbox.sqlite3"
    log = AuditLog(path)
    a = log.record("alice", "move", {"target_in": [10, 5, 2]}, True, remote="127.0.0.1")
    b = log.record("bob", "move", {"target_in": [10, 5, 2]}, False, reason="control held by alice")
    assert b > a
    log.close()
    log = AuditLog(path)
    rows = log.entries()
    assert [r["client_id"] for r in rows] == ["bob", "alice"]
    assert rows[0]["accepted"] is False and "alice" in rows[0]["reason"]
    assert rows[1]["detail"] == {"target_in": [10, 5, 2]}
    assert [r["id"] for r in log.entries(before_id=b)] == [a]
    log.close()


def test_service_settings_carry_auth_token_and_timeouts_from_the_environment():
    from app.settings import ServiceSettings

    s = ServiceSettings.from_env({"WINGBOX_TOKEN": "a-chosen-token-123", "WINGBOX_CONTROL_TIMEOUT_S": "5",
                                  "WINGBOX_WATCHDOG_S": "0.5", "WINGBOX_AUTH": "true"})
    assert s.token == "a-chosen-token-123" and s.control_timeout_s == 5.0 and s.watchdog_s == 0.5 and s.auth
    assert "a-chosen-token-123" not in repr(s)  # never in a log line by accident
    assert ServiceSettings.from_env({"WINGBOX_TOKEN": ""}).token is None  # empty: generate one
    assert ServiceSettings.from_env({}, auth=False).auth is False
    for bad in ({"WINGBOX_TOKEN": "short"}, {"WINGBOX_TOKEN": "has spaces in it"},
                {"WINGBOX_CONTROL_TIMEOUT_S": "0"}, {"WINGBOX_WATCHDOG_S": "nan"}):
        with pytest.raises(ValueError):
            ServiceSettings.from_env(bad)
