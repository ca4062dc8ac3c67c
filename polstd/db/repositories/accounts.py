"""Users, their API tokens and browser sessions (only hashes of secrets are stored)."""

from __future__ import annotations

import datetime as dt

from sqlalchemy import select, update

from polstd.db.models import ApiToken, User, WebSession, utcnow
from polstd.db.records import UserRecord, WebSessionRecord
from polstd.db.repositories.common import Repository
from polstd.errors import InputError, NotFoundError


def _record(user: User) -> UserRecord:
    return UserRecord(
        id=user.id,
        name=user.name,
        role=user.role,
        disabled=user.disabled,
        created_at=user.created_at,
        has_password=user.password_hash is not None,
    )


class AccountRepository(Repository):
    """Accounts by name; tokens and sessions by the hash of their secret."""

    def _user(self, name: str) -> User:
        user = self.session.scalars(select(User).where(User.name == name)).first()
        if user is None:
            raise NotFoundError(f"no user named {name!r} (see 'polstd user list')")
        return user

    def add(self, name: str, role: str, password_hash: str | None) -> UserRecord:
        if self.session.scalar(select(User.id).where(User.name == name)) is not None:
            raise InputError(f"a user named {name!r} exists", field="name")
        user = User(name=name, role=role, password_hash=password_hash, disabled=False)
        self.session.add(user)
        self.session.flush()
        return _record(user)

    def get(self, name: str) -> UserRecord:
        return _record(self._user(name))

    def password_hash(self, name: str) -> tuple[UserRecord, str | None] | None:
        """The user and their password hash (None when there is no such user)."""
        user = self.session.scalars(select(User).where(User.name == name)).first()
        return None if user is None else (_record(user), user.password_hash)

    def all(self) -> list[UserRecord]:
        return [_record(u) for u in self.session.scalars(select(User).order_by(User.name))]

    def set_disabled(self, name: str, disabled: bool = True) -> None:
        self._user(name).disabled = disabled

    def add_token(self, name: str, token_hash: str, label: str | None) -> int:
        token = ApiToken(user_id=self._user(name).id, token_hash=token_hash, label=label)
        self.session.add(token)
        self.session.flush()
        return token.id

    def revoke_tokens(self, name: str, token_id: int | None = None) -> int:
        """Revoke a user's tokens (one, or all); returns how many were live."""
        query = update(ApiToken).where(ApiToken.user_id == self._user(name).id, ApiToken.revoked_at.is_(None))
        if token_id is not None:
            query = query.where(ApiToken.id == token_id)
        return self.session.execute(query.values(revoked_at=utcnow())).rowcount  # type: ignore[attr-defined]

    def user_for_token(self, token_hash: str) -> UserRecord | None:
        """The enabled user of a live token."""
        user = self.session.scalars(
            select(User)
            .join(ApiToken, ApiToken.user_id == User.id)
            .where(ApiToken.token_hash == token_hash, ApiToken.revoked_at.is_(None), User.disabled.is_(False))
        ).first()
        return None if user is None else _record(user)

    def add_session(self, name: str, token_hash: str, csrf_token: str, expires_at: dt.datetime) -> None:
        self.session.add(
            WebSession(
                user_id=self._user(name).id,
                token_hash=token_hash,
                csrf_token=csrf_token,
                expires_at=expires_at,
            )
        )
        self.session.flush()

    def web_session(self, token_hash: str, now: dt.datetime) -> WebSessionRecord | None:
        """The live session of a cookie (an enabled user, not expired)."""
        row = self.session.execute(
            select(User, WebSession)
            .join(WebSession, WebSession.user_id == User.id)
            .where(WebSession.token_hash == token_hash, User.disabled.is_(False))
        ).first()
        if row is None or row[1].expires_at <= now:
            return None
        return WebSessionRecord(_record(row[0]), row[1].csrf_token, row[1].expires_at)

    def end_session(self, token_hash: str) -> None:
        session = self.session.scalars(select(WebSession).where(WebSession.token_hash == token_hash)).first()
        if session is not None:
            self.session.delete(session)
