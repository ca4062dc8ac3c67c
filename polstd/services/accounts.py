"""Accounts of the team service: users and roles, API tokens, browser sessions, and who may do what.

Secrets are never stored: passwords as scrypt hashes (memory-hard, 16 MiB per hash, from the standard
library), tokens and session cookies as their SHA-256 (they are 256-bit random values, so a fast hash is
enough).  A token is shown once, when it is created.
"""

from __future__ import annotations

import base64
import datetime as dt
import hashlib
import hmac
import secrets

from polstd.db.records import UserRecord, WebSessionRecord
from polstd.errors import InputError, PermissionDeniedError
from polstd.names import check_name

ROLES = ("observer", "admin")
#: What each action needs: ``read`` anyone (unless the service is private), ``write`` an observer or an
#: admin (ingest, run and save budgets, create sets), ``admin`` an admin (constants, deletions, accounts).
ACTION_ROLES = {"write": ("observer", "admin"), "admin": ("admin",)}
SESSION_HOURS = 12
MIN_PASSWORD_LENGTH = 8
_SCRYPT = {"n": 2**14, "r": 8, "p": 1}  # 16 MiB: memory-hard


def hash_password(password: str) -> str:
    """``scrypt$N$r$p$salt$hash`` (base64)."""
    if len(password) < MIN_PASSWORD_LENGTH:
        raise InputError(f"at least {MIN_PASSWORD_LENGTH} characters", field="password")
    salt = secrets.token_bytes(16)
    digest = hashlib.scrypt(password.encode(), salt=salt, dklen=32, **_SCRYPT)
    parts = [str(_SCRYPT[k]) for k in ("n", "r", "p")] + [
        base64.b64encode(x).decode() for x in (salt, digest)
    ]
    return "scrypt$" + "$".join(parts)


def verify_password(password: str, stored: str | None) -> bool:
    if not stored or not stored.startswith("scrypt$"):
        return False
    _, n, r, p, salt, digest = stored.split("$")
    trial = hashlib.scrypt(
        password.encode(), salt=base64.b64decode(salt), dklen=32, n=int(n), r=int(r), p=int(p)
    )
    return hmac.compare_digest(trial, base64.b64decode(digest))


def secret_hash(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def add_user(uow, name: str, role: str, password: str | None = None, *, by: str | None = None) -> UserRecord:
    """A new account (``role``: observer or admin); without a password it signs in with tokens only."""
    if role not in ROLES:
        raise InputError(f"choose observer or admin, got {role!r}", field="role")
    name = check_name(name, field="name")
    password_hash = None if password is None else hash_password(password)
    with uow.writes():
        user = uow.accounts.add(name, role, password_hash)
        uow.audit.add(by, "create", f"user {name}", {"role": role})
        uow.commit()
    return user


def list_users(uow) -> list[UserRecord]:
    with uow:
        return uow.accounts.all()


def disable_user(uow, name: str, *, by: str | None = None) -> None:
    """Disable an account: its tokens and sessions stop working (the audit log keeps its name)."""
    with uow.writes():
        uow.accounts.set_disabled(name)
        uow.audit.add(by, "disable", f"user {name}")
        uow.commit()


def create_token(uow, name: str, label: str | None = None, *, by: str | None = None) -> tuple[int, str]:
    """A new bearer token for ``name``: (its id, the token — shown once, stored only as a hash)."""
    token = "polstd_" + secrets.token_urlsafe(32)
    with uow.writes():
        token_id = uow.accounts.add_token(name, secret_hash(token), label)
        uow.audit.add(by, "create", f"token {token_id} of {name}")
        uow.commit()
    return token_id, token


def revoke_tokens(uow, name: str, token_id: int | None = None, *, by: str | None = None) -> int:
    """Revoke one token of ``name``, or all of them; returns how many were live."""
    with uow.writes():
        count = uow.accounts.revoke_tokens(name, token_id)
        uow.audit.add(by, "revoke", f"token {token_id if token_id is not None else 'all'} of {name}")
        uow.commit()
    return count


def user_for_token(uow, token: str) -> UserRecord | None:
    with uow:
        return uow.accounts.user_for_token(secret_hash(token))


def login(uow, name: str, password: str) -> tuple[str, WebSessionRecord] | None:
    """A new browser session for a right password: (the cookie value, the session); None otherwise."""
    with uow:
        found = uow.accounts.password_hash(name)
    if found is None or found[0].disabled or not verify_password(password, found[1]):
        return None
    cookie, csrf = secrets.token_urlsafe(32), secrets.token_urlsafe(32)
    expires = dt.datetime.now(dt.UTC) + dt.timedelta(hours=SESSION_HOURS)
    with uow.writes():
        uow.accounts.add_session(name, secret_hash(cookie), csrf, expires)
        uow.audit.add(name, "login", f"user {name}")
        uow.commit()
    return cookie, WebSessionRecord(found[0], csrf, expires)


def web_session(uow, cookie: str) -> WebSessionRecord | None:
    with uow:
        return uow.accounts.web_session(secret_hash(cookie), dt.datetime.now(dt.UTC))


def logout(uow, cookie: str) -> None:
    with uow.writes():
        uow.accounts.end_session(secret_hash(cookie))
        uow.commit()


def require(user: UserRecord | None, action: str) -> None:
    """PermissionDeniedError unless ``user`` may do ``action`` (``write`` or ``admin``)."""
    if user is None:
        raise PermissionDeniedError(f"{action} needs an account: sign in or send a token", needs_account=True)
    if user.role not in ACTION_ROLES[action]:
        raise PermissionDeniedError(
            f"{action} needs the role {' or '.join(ACTION_ROLES[action])}; {user.name} is {user.role}"
        )


def audit_log(uow, limit: int = 500) -> list[dict]:
    from polstd.times import iso_utc

    with uow:
        entries = uow.audit.list(limit)
    return [
        {
            "id": e.id,
            "at": iso_utc(e.at),
            "user": e.user_name,
            "action": e.action,
            "object": e.object,
            "details": e.details,
        }
        for e in entries
    ]
