"""The override lease: holds while renewed, lapses on its own, releases, ignores stale news."""

from __future__ import annotations

from agents.local_view.override import OverrideLease
from team.messages import LocalOverride


def override(
    seq: int, sent: float, lease: float = 0.5, release: bool = False, who: str = "op"
) -> LocalOverride:
    return LocalOverride(seq, sent, lease, (0.1, 0.0, 0.2), release=release, operator=who)


def test_lease_holds_then_lapses() -> None:
    lease = OverrideLease()
    lease.update(override(1, 100.0), received_wall=100.01)
    held = lease.active(100.3)
    assert held is not None and held.twist == (0.1, 0.0, 0.2)
    # 0.5 s from sent_wall 100.0: gone at 100.5, and it stays gone.
    assert lease.active(100.5) is None
    assert lease.active(100.2) is None


def test_renewals_extend_the_lease() -> None:
    lease = OverrideLease()
    for i in range(5):
        lease.update(override(i, 100.0 + 0.2 * i), received_wall=100.0 + 0.2 * i)
    assert lease.active(101.2) is not None  # last renewal at 100.8 + 0.5
    assert lease.active(101.3) is None
    assert lease.grants == 1


def test_release_ends_it_and_a_late_renewal_cannot_revive_it() -> None:
    lease = OverrideLease()
    lease.update(override(1, 100.0), 100.0)
    lease.update(override(3, 100.1, release=True), 100.1)
    assert lease.active(100.15) is None
    lease.update(override(2, 100.05), 100.2)  # overtaken on the way
    assert lease.active(100.2) is None


def test_a_clock_ahead_cannot_stretch_the_lease() -> None:
    # The operator's clock runs 10 s ahead: the lease runs from receipt instead.
    lease = OverrideLease()
    lease.update(override(1, 110.0), received_wall=100.0)
    assert lease.active(100.4) is not None
    assert lease.active(100.5) is None


def test_lapsed_on_arrival_and_overlong_leases() -> None:
    lease = OverrideLease(max_lease_s=2.0)
    lease.update(override(1, 100.0, lease=0.5), received_wall=101.0)
    assert lease.active(101.0) is None
    lease.update(override(2, 101.0, lease=60.0), received_wall=101.0)
    assert lease.active(102.9) is not None
    assert lease.active(103.0) is None


def test_a_restarted_operator_tool_is_heard() -> None:
    lease = OverrideLease()
    lease.update(override(50, 100.0), 100.0)
    assert lease.active(100.6) is None
    lease.update(override(0, 200.0), 200.0)  # seq starts over, but sent later
    assert lease.active(200.1) is not None
