"""`calbench user create NAME --role technician|admin|viewer [--data-dir DIR]`.

The password is asked twice on a terminal; when standard input is not a terminal (a script,
a container's entry point), one line is read from it instead.
"""

from __future__ import annotations

import getpass
import sys
from pathlib import Path
from typing import Annotated

import typer

from calbench.cli import user_app
from calbench.cli._store import DATA_DIR_HELP, open_store, settings_for
from calbench.errors import InvalidInputError

# store.auth.USER_ROLES, written out so that `--help` need not import the store (SQLAlchemy,
# argon2); tests/cli/test_startup.py checks that the two agree
USER_ROLES = ("admin", "technician", "viewer")


@user_app.command("create")
def user_create(
    name: Annotated[str, typer.Argument(help="the user's login name")],
    role: Annotated[str, typer.Option("--role", help=" | ".join(USER_ROLES))],
    data_dir: Annotated[Path | None, typer.Option("--data-dir", help=DATA_DIR_HELP)] = None,
) -> None:
    """Create a user of the workbench (asks for the password)."""
    from sqlmodel import Session

    from calbench.store.auth import check_role
    from calbench.store.users import create_user

    check_role(role, USER_ROLES, "user")  # before asking for a password
    password = read_password()
    settings = settings_for(data_dir)
    with Session(open_store(settings)) as db:
        user = create_user(db, name=name, password=password, role=role)
    typer.echo(f"user {user.name} created ({user.role}) in {settings.data_dir}")


def read_password() -> str:
    """The new password: asked twice on a terminal, else one line of standard input."""
    if sys.stdin.isatty():
        password = getpass.getpass("Password: ")
        if getpass.getpass("Repeat password: ") != password:
            raise InvalidInputError("the two passwords differ")
    else:
        password = sys.stdin.readline().rstrip("\r\n")
    if not password:
        raise InvalidInputError("no password given (one line on standard input)")
    return password
