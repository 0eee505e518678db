"""User-facing errors: one line, naming the field and the fix, never a traceback."""


class UserError(Exception):
    """A mistake in user input (scene, material, CSV, command line).

    The message is printed as a single line prefixed with ``epdem: error:`` and
    the process exits with status 2.
    """


class BlowUpError(UserError):
    """The integration blew up: the state at hand is not worth writing (the last checkpoint is
    the last good one)."""


def check_writable(path, option: str):
    """Fail now, with one line, if an output file cannot be written (rather than at the end of a
    run, with a traceback): creates the folder, as the writers do, and tries a scratch file."""
    from pathlib import Path

    target = Path(path)
    probe = target.with_name(target.name + ".epdem-probe")
    blocking = next((d for d in reversed(target.parents) if d.exists() and not d.is_dir()), None)
    if blocking is not None:
        raise UserError(f"{option} {path}: {blocking} is a file, not a folder; choose another path")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot write there ({exc.strerror or exc}); choose another path") from None
