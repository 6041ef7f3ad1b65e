"""Repository of users and API tokens.

Functions take the SQLModel `Session` first, keyword-only arguments after it, commit what they
write, and return None for what is not found. A token's plaintext exists only in the return
value of `create_token`; the store keeps its sha256.
"""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import select as sa_select
from sqlmodel import Session, col, select

from calbench.errors import ConflictError, InvalidInputError
from calbench.store import auth
from calbench.store.models import ApiToken, User, utcnow

# last_used_at is written at most this often per token, so the scheduler's reads stay reads
TOKEN_TOUCH_INTERVAL = timedelta(seconds=60)


def create_user(session: Session, *, name: str, password: str, role: str) -> User:
    """A new user with an argon2 hash of `password`; InvalidInputError for a taken name, a bad
    role or a short password."""
    auth.check_role(role, auth.USER_ROLES, "user")
    name = name.strip()
    if not name or len(name) > 64:
        raise InvalidInputError("a user name has 1 to 64 characters")
    if get_user(session, name=name) is not None:
        raise ConflictError(f"user {name!r} exists already")
    user = User(name=name, password_hash=auth.hash_password(password), role=role)
    session.add(user)
    session.commit()
    session.refresh(user)
    return user


def get_user(session: Session, *, name: str) -> User | None:
    """The user called `name`, None if there is none."""
    return session.exec(select(User).where(User.name == name)).first()


def get_user_by_id(session: Session, *, user_id: int) -> User | None:
    """The user with id `user_id`, None if there is none."""
    return session.get(User, user_id)


def list_users(session: Session) -> list[User]:
    """All users, by name."""
    return list(session.exec(select(User).order_by(col(User.name))))


def authenticate(session: Session, *, name: str, password: str) -> User | None:
    """The user when `name` and `password` match, else None (an unknown name takes as long
    as a wrong password). A hash made with older parameters is renewed on success."""
    user = get_user(session, name=name)
    if user is None:
        auth.verify_password(auth.DUMMY_HASH, password)
        return None
    if not auth.verify_password(user.password_hash, password):
        return None
    if auth.needs_rehash(user.password_hash):
        user.password_hash = auth.hash_password(password)
        session.add(user)
        session.commit()
        session.refresh(user)
    return user


def create_token(session: Session, *, role: str, label: str = "") -> tuple[str, ApiToken]:
    """A new token of `role` (scheduler, technician): the plaintext (shown once, never stored)
    and its row."""
    auth.check_role(role, auth.TOKEN_ROLES, "token")
    plaintext = auth.new_token()
    row = ApiToken(token_hash=auth.token_hash(plaintext), role=role, label=label)
    session.add(row)
    session.commit()
    session.refresh(row)
    return plaintext, row


def verify_token(session: Session, *, plaintext: str, touch: bool = True) -> ApiToken | None:
    """The live token row for `plaintext`, None when it is unknown or revoked.

    One sha256 and one select on the unique index; with `touch`, `last_used_at` is written
    only when it is older than a minute.
    """
    if not plaintext.startswith(auth.TOKEN_PREFIX) or len(plaintext) > 128:
        return None
    row = session.exec(
        select(ApiToken).where(ApiToken.token_hash == auth.token_hash(plaintext))
    ).first()
    if row is None or row.revoked_at is not None:
        return None
    now = utcnow()
    if touch and (row.last_used_at is None or now - row.last_used_at > TOKEN_TOUCH_INTERVAL):
        row.last_used_at = now
        session.add(row)
        session.commit()
        session.refresh(row)
    return row


def token_role(session: Session, *, plaintext: str) -> str | None:
    """The role of a live token, None for an unknown or revoked one: the read-only fast path
    (a single Core select of one column, no ORM object)."""
    if not plaintext.startswith(auth.TOKEN_PREFIX) or len(plaintext) > 128:
        return None
    query = sa_select(ApiToken.__table__.c.role).where(  # type: ignore[attr-defined]
        ApiToken.__table__.c.token_hash == auth.token_hash(plaintext),  # type: ignore[attr-defined]
        ApiToken.__table__.c.revoked_at.is_(None),  # type: ignore[attr-defined]
    )
    return session.execute(query).scalar_one_or_none()


def revoke_token(session: Session, *, token_id: int) -> ApiToken | None:
    """Revoke token `token_id` (from then on it is refused); None if there is no such token.
    Revoking twice keeps the first time."""
    row = session.get(ApiToken, token_id)
    if row is None:
        return None
    if row.revoked_at is None:
        row.revoked_at = utcnow()
        session.add(row)
        session.commit()
        session.refresh(row)
    return row


def list_tokens(session: Session) -> list[ApiToken]:
    """All tokens, revoked ones included, oldest first (hashes only, never the tokens)."""
    return list(session.exec(select(ApiToken).order_by(col(ApiToken.id))))
