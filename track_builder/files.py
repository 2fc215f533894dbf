"""The one way files are read and written, for every command of the project.

Reading (:func:`read_input_bytes`, :func:`read_input_text`, :func:`read_toml`,
:func:`read_json`, :func:`open_input`): a path is opened without blocking (a FIFO does not
hang the open), must be a regular file (a FIFO, ``/dev/zero`` or a folder is refused at
once) and at most ``max_bytes`` long (checked before reading, and again while reading, so a
file that grows is cut off). Text must be UTF-8. Every refusal is an :class:`InputFileError`
``FILE: field '<file>': expected E, got G`` (the project's one message of a bad field).

Writing (:func:`atomic_output`, :class:`Staging`, :func:`claim_new`): data goes to a
temporary file created exclusively (``O_CREAT | O_EXCL | O_NOFOLLOW``) in the target's own
folder under a fresh random name, short enough that a legal 255-byte target name never
pushes it over ``NAME_MAX``; an existing file or symbolic link at that name is never opened,
so nothing outside the folder is ever written through a link. It is then moved onto the
target: without ``replace`` by a hard link, which fails if the target exists (so a name that
appeared meanwhile, e.g. from a second writer, is never replaced), with ``replace`` by an
atomic rename. :func:`check_target` is the one ``--force`` rule: an existing target is
refused (:class:`OutputExistsError`, naming it, exit code 2) unless ``force``; a folder, FIFO
or device is never replaced. An OS error while writing names the target, not the temporary.

Folders (:func:`make_folder`): every writer makes its output's folders through it, and it
remembers each folder it made; a command that fails or is interrupted removes those of them
that are still empty (:func:`remove_made_folders`), so nothing partial is left behind, not
even an empty ``--out`` folder on a full disk.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import json
import math
import os
import secrets
import stat
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from track_builder.errors import FieldError
from track_builder.fields import Fields

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

MAX_INPUT_BYTES = 16 << 20  # a scene, spec, sweep, calibration or band file, a CSV
NAME_MAX = 255  # bytes of one path component (Linux, macOS, Windows)
_TOKEN_BYTES = 4  # 8 hex digits of the temporary name
_made_folders: list[Path] = []  # folders this process made (make_folder), oldest first


class InputFileError(FieldError):
    """An input file cannot be read as what it should be (missing, not a regular file, too
    large, not UTF-8, not TOML/JSON): ``FILE: field '<file>': expected E, got G``."""


class OutputError(ValueError):
    """An output cannot be written without destroying something, or at all."""


class OutputExistsError(OutputError):
    """The output exists and ``--force`` was not given."""


# ------------------------------------------------------------------------------ reading


def open_input(
    path: str | Path,
    what: str = "input",
    max_bytes: int | None = MAX_INPUT_BYTES,
    error: type[FieldError] = InputFileError,
) -> IO[bytes]:
    """An open binary file of the regular file ``path`` (at most ``max_bytes``, None: no
    cap); ``error(path, "<file>", ...)`` if it is missing, not a regular file or too big."""
    path = Path(path)
    where = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(where, "<file>", f"an existing {what} file", "no such file") from None
    except IsADirectoryError:
        raise error(where, "<file>", f"{_a(what)} file", "a folder") from None
    except OSError as e:  # permission denied and the like: the OS error, naming the path
        if e.filename is None:
            e.filename = where
        raise
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise error(where, "<file>", f"{_a(what)} file", "a folder")
        if not stat.S_ISREG(st.st_mode):
            raise error(where, "<file>", f"a regular {what} file", "a FIFO, device or socket")
        if max_bytes is not None and st.st_size > max_bytes:
            raise error(
                where,
                "<file>",
                f"{_a(what)} file of at most {_size_text(max_bytes)}",
                f"{st.st_size:,} bytes",
            )
        # blocking reads again (O_NONBLOCK only kept the open of a FIFO from hanging)
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def _a(what: str) -> str:
    """``what`` with its indefinite article ("a scene", "an alignment CSV")."""
    return ("an " if what[:1].lower() in "aeiou" else "a ") + what


def _size_text(n: int) -> str:
    return f"{n >> 20} MB" if n >= 1 << 20 else f"{n:,} bytes"


def read_input_bytes(
    path: str | Path,
    what: str = "input",
    max_bytes: int = MAX_INPUT_BYTES,
    error: type[FieldError] = InputFileError,
) -> bytes:
    """The bytes of the regular file ``path`` (see :func:`open_input`)."""
    with open_input(path, what, max_bytes, error) as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:  # grew since the check
        raise error(str(path), "<file>", f"{_a(what)} file of at most {_size_text(max_bytes)}")
    return data


def read_input_text(
    path: str | Path,
    what: str = "input",
    max_bytes: int = MAX_INPUT_BYTES,
    error: type[FieldError] = InputFileError,
) -> str:
    """The UTF-8 text of the regular file ``path`` (see :func:`open_input`)."""
    data = read_input_bytes(path, what, max_bytes, error)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(
            str(path), "<file>", f"UTF-8 text ({what})", f"undecodable byte at position {e.start}"
        ) from None


def read_toml(
    path: str | Path,
    what: str = "input",
    max_bytes: int = MAX_INPUT_BYTES,
    error: type[FieldError] = InputFileError,
) -> dict[str, Any]:
    """The parsed TOML of the ``what`` file ``path`` (size cap, UTF-8, see module doc)."""
    return _parsed(path, what, max_bytes, error, "TOML", tomllib.loads, tomllib.TOMLDecodeError)


def read_json(
    path: str | Path,
    what: str = "input",
    max_bytes: int = MAX_INPUT_BYTES,
    error: type[FieldError] = InputFileError,
) -> Any:
    """The parsed JSON of the ``what`` file ``path`` (size cap, UTF-8)."""
    return _parsed(path, what, max_bytes, error, "JSON", json.loads, (ValueError, RecursionError))


def loads_toml(
    text: str, where: str | Path, error: type[FieldError] = InputFileError
) -> dict[str, Any]:
    """The parsed TOML ``text`` of ``where`` (e.g. a file checked before it is written);
    ``error(where, "<file>", "valid TOML (...)")`` if it is not TOML."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(str(where), "<file>", f"valid TOML ({e})") from None


def _parsed(path, what, max_bytes, error, kind, loads, errors) -> Any:
    text = read_input_text(path, what, max_bytes, error)
    try:
        return loads(text)
    except errors as e:
        raise error(str(path), "<file>", f"valid {kind} ({e})") from None


def expect_type(
    file: str | Path,
    field: str,
    value: Any,
    types: type | tuple[type, ...],
    expected: str,
    error: type[FieldError] = InputFileError,
) -> Any:
    """``value`` if it is of ``types`` (a bool is not a number), else ``error(file, field,
    expected, got)`` (:meth:`track_builder.fields.Fields.of_type`)."""
    return Fields(str(file), error).of_type(field, value, types, expected)


# ------------------------------------------------------------------------------ writing


def check_target(path: str | Path, *, force: bool = False, what: str = "output") -> bool:
    """The one ``--force`` rule: True if ``path`` exists (and ``force`` allows replacing it),
    False if it does not. Never replaces a folder, a FIFO, a device or a socket; refuses an
    existing file (or link) unless ``force`` (OutputExistsError naming it)."""
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        parent = path.parent
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{path}: {parent} is not a folder") from None
        return False
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{path}: is a folder; give a file name for the {what}")
    if not (stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode)):
        raise OutputError(
            f"{path}: not a regular file (a FIFO, device or socket); refusing to replace it"
        )
    if not force:
        raise OutputExistsError(
            f"{path}: exists; refusing to overwrite it (use --force to replace it)"
        )
    return True


def count_arg(low: int, high: int) -> Callable[[str], int]:
    """An argparse ``type=`` for a count option (points, descents, steps, ...): a whole
    number in [low, high], written ``2000000`` or ``2e6``. A refusal is argparse's one line
    ``argument --points: expected ...`` and exit code 2, before anything is built, so a count
    that would run for days or fill the disk is never started."""

    def count(text: str) -> int:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not (math.isfinite(v) and v == int(v) and low <= v <= high):
            raise argparse.ArgumentTypeError(
                f"expected a whole number in [{low:g}, {high:g}], got {text!r}"
            )
        return int(v)

    return count


def make_folder(path: str | Path) -> Path:
    """``mkdir -p path``, remembering each folder it makes (for :func:`remove_made_folders`);
    a folder made meanwhile by another process is not this process's."""
    path = Path(path)
    missing = []
    here = path
    while not os.path.lexists(here) and here.parent != here:
        missing.append(here)
        here = here.parent
    if not os.path.isdir(here):  # a file (or a dangling link) where a folder must be
        err = errno.EEXIST if here == path else errno.ENOTDIR
        raise OSError(err, os.strerror(err), str(here if here == path else path))
    for folder in reversed(missing):
        try:
            os.mkdir(folder)
        except FileExistsError:
            if os.path.isdir(folder):
                continue  # made meanwhile by another process
            raise
        _made_folders.append(folder)
    return path


def remove_made_folders() -> list[Path]:
    """Remove the folders :func:`make_folder` made in this process that are empty (newest
    first, so a chain of new parents goes too); a folder holding anything stays. Returns
    the removed ones; forgets them all."""
    removed = []
    for folder in reversed(_made_folders):
        try:
            os.rmdir(folder)
            removed.append(folder)
        except OSError:
            pass  # not empty, or gone already
    _made_folders.clear()
    return removed


def forget_made_folders() -> None:
    """The folders made so far are the command's result: keep them (a finished command)."""
    _made_folders.clear()


def temp_name(path: str | Path, tag: str = "tmp") -> Path:
    """A fresh hidden name beside ``path``: ``.<name cut short>.<random>.<tag>``, never
    longer than NAME_MAX bytes whatever the length of ``path``'s name."""
    path = Path(path)
    token = secrets.token_hex(_TOKEN_BYTES)
    tail = f".{token}.{tag}"
    room = NAME_MAX - 1 - len(tail.encode())
    head = os.fsencode(path.name)[:room].decode("utf-8", "ignore")
    while len(os.fsencode(head)) > room:  # a surrogate-escaped byte cut in half
        head = head[:-1]
    return path.with_name(f".{head}{tail}")


def create_temp(path: str | Path, tag: str = "tmp") -> tuple[Path, int]:
    """(name, descriptor) of a new empty file beside ``path``, created exclusively: never on
    an existing name, never through a symbolic link. Mode 0666 less the umask."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    flags |= getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = temp_name(path, tag)
        try:
            return tmp, os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue  # someone holds that name (or a link sits there): take another
        except OSError as e:
            raise named(e, Path(path)) from None
    raise OutputError(f"{path}: no free temporary name in {Path(path).parent}")  # pragma: no cover


def named(e: OSError, path: Path) -> OSError:
    """The OS error ``e`` naming ``path`` (the target) instead of a temporary name."""
    if e.strerror is None:  # an error with a message only: its text says it all
        return e
    if e.filename is None or Path(os.fsdecode(e.filename)).name.startswith("."):
        e.filename = str(path)
        e.filename2 = None
    return e


def named_in(e: OSError, out: str | Path, tmp: str | Path) -> OSError:
    """The OS error ``e`` of writing into the staging folder ``tmp`` of ``out`` naming what
    it was writing under ``out`` (``tmp/x.png`` -> ``out/x.png``), or ``out`` itself when the
    error names no file (a full disk inside a library's write)."""
    if e.strerror is None:
        return e
    if e.filename is None:
        e.filename, e.filename2 = str(out), None
        return e
    try:
        rel = Path(os.fsdecode(e.filename)).relative_to(tmp)
    except ValueError:
        return e
    e.filename, e.filename2 = str(Path(out) / rel), None
    return e


def commit(tmp: Path, path: Path, *, replace: bool) -> None:
    """Move the finished temporary file ``tmp`` onto ``path``. Without ``replace`` the
    target must not exist (hard link, which fails on an existing name; OutputExistsError);
    with it the target is replaced atomically."""
    if replace:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path, follow_symlinks=False)
    except FileExistsError:
        raise OutputExistsError(
            f"{path}: exists (written by someone else meanwhile); refusing to overwrite it "
            "(use --force to replace it)"
        ) from None
    except OSError as e:
        if e.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EXDEV, errno.EMLINK):
            raise
        # a file system without hard links: check, then rename (a narrow race remains)
        if os.path.lexists(path):
            raise OutputExistsError(
                f"{path}: exists; refusing to overwrite it (use --force to replace it)"
            ) from None
        os.rename(tmp, path)
        return
    os.unlink(tmp)


def _unlink_quietly(path: Path) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


@contextlib.contextmanager
def atomic_output(
    path: str | Path,
    *,
    force: bool = False,
    text: bool = False,
    durable: bool = False,
    what: str = "output",
    checked: bool = False,
) -> Iterator[IO[Any]]:
    """A file object to write ``path`` through: on success the finished file appears at
    ``path`` whole (module docstring); on any error the temporary is removed and nothing
    changes. ``text``: a UTF-8 text file (newline=""). ``durable``: fsync before the move.
    ``checked``: the caller already applied :func:`check_target` (the replace is allowed)."""
    path = Path(path)
    replace = True if checked else check_target(path, force=force, what=what)
    tmp, fd = create_temp(path)
    fh: IO[Any] = os.fdopen(fd, "w", encoding="utf-8", newline="") if text else os.fdopen(fd, "wb")
    try:
        try:
            yield fh
            fh.flush()
            if durable:
                os.fsync(fh.fileno())
        finally:
            fh.close()
        commit(tmp, path, replace=replace or force)
    except OSError as e:
        _unlink_quietly(tmp)
        raise named(e, path) from None
    except BaseException:
        _unlink_quietly(tmp)
        raise


def write_atomic(
    path: str | Path,
    data: bytes | str | Callable[[IO[Any]], None],
    *,
    force: bool = False,
    durable: bool = False,
    what: str = "output",
    checked: bool = False,
) -> Path:
    """Write ``data`` (bytes, text, or a function writing to a binary file object) to
    ``path`` through :func:`atomic_output`; returns ``path``."""
    with atomic_output(
        path, force=force, durable=durable, what=what, checked=checked, text=isinstance(data, str)
    ) as fh:
        if callable(data):
            data(fh)
        else:
            fh.write(data)
    return Path(path)


class Staging:
    """Several outputs that appear together or not at all: :meth:`open` each (checked by
    the ``--force`` rule at once), write, then :meth:`commit`; :meth:`discard` (or leaving a
    ``with`` block by an error) removes every temporary and every target already moved in
    that did not exist before."""

    def __init__(self, *, force: bool = False) -> None:
        self.force = force
        self._staged: list[tuple[Path, Path, bool]] = []  # (tmp, target, replace)
        self._open: list[IO[Any]] = []

    def check(self, path: str | Path, what: str = "output") -> bool:
        """Apply the ``--force`` rule to ``path`` before anything is computed."""
        return check_target(path, force=self.force, what=what)

    def open(self, path: str | Path, *, text: bool = False) -> IO[Any]:
        """A file object for ``path`` (written to its temporary until :meth:`commit`)."""
        path = Path(path)
        replace = check_target(path, force=self.force)
        tmp, fd = create_temp(path)
        self._staged.append((tmp, path, replace))
        fh = os.fdopen(fd, "w", encoding="utf-8", newline="") if text else os.fdopen(fd, "wb")
        self._open.append(fh)
        return fh

    def commit(self) -> None:
        """Close every file and move each onto its target (module docstring)."""
        done: list[Path] = []
        try:
            for fh in self._open:
                fh.close()
            for tmp, path, replace in self._staged:
                try:
                    commit(tmp, path, replace=replace)
                except OSError as e:
                    raise named(e, path) from None
                if not replace:
                    done.append(path)
        except BaseException:
            for p in done:  # all or nothing: what this staging created goes again
                _unlink_quietly(p)
            self.discard()
            raise
        self._staged.clear()

    def discard(self) -> None:
        """Remove every temporary file (nothing reaches a target)."""
        for fh in self._open:
            with contextlib.suppress(OSError):
                fh.close()
        for tmp, _, _ in self._staged:
            _unlink_quietly(tmp)
        self._staged.clear()
        self._open.clear()

    def __enter__(self) -> Staging:
        return self

    def __exit__(self, kind: Any, value: Any, tb: Any) -> None:
        if kind is not None:
            self.discard()


def lock_new(fh: IO[Any]) -> None:
    """Hold an exclusive advisory lock on the open file ``fh`` (a writer's own new file,
    until it is closed): :func:`busy` then tells other writers that it is in use."""
    try:
        import fcntl

        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except (ImportError, OSError):  # no flock here: best effort
        pass


def busy(path: str | Path) -> bool:
    """True if a writer holds :func:`lock_new`'s lock on the file at ``path``."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - non-POSIX
        return False
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)
    return False


def check_folder_target(path: str | Path, *, force: bool = False, what: str = "output") -> bool:
    """The ``--force`` rule for an output folder: True if it exists and holds files (which
    ``force`` allows replacing), False if it is absent or empty; never a file's place."""
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return False
    if not stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{path}: exists and is not a folder; give a folder for the {what}")
    if not any(os.scandir(path)):
        return False
    if not force:
        raise OutputExistsError(
            f"{path}: folder exists and is not empty; refusing to write into it "
            "(use --force to replace its files)"
        )
    return True


def make_temp_dir(path: str | Path, tag: str = "tmp") -> Path:
    """A new empty staging folder beside ``path`` (exclusive mkdir, a bounded name; mode
    0777 less the umask, so the published folder gets the user's usual permissions)."""
    path = Path(path)
    for _ in range(100):
        tmp = temp_name(path, tag)
        try:
            os.mkdir(tmp)
            return tmp
        except FileExistsError:
            continue
        except OSError as e:
            raise named(e, path) from None
    raise OutputError(f"{path}: no free temporary name in {path.parent}")  # pragma: no cover


def publish_dir(tmp: Path, out: Path, names: list[str], *, replace: bool) -> None:
    """Move the files ``names`` of the staging folder ``tmp`` into the folder ``out``: the
    whole folder at once when ``out`` is absent or empty, else file by file (``replace``:
    the folder was allowed by :func:`check_folder_target`)."""
    try:
        if not replace:
            with contextlib.suppress(FileNotFoundError, OSError):
                os.rmdir(out)  # an empty folder is taken over
            try:
                os.rename(tmp, out)
                return
            except OSError as e:
                if e.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
                raise OutputExistsError(
                    f"{out}: folder appeared meanwhile; refusing to write into it "
                    "(use --force to replace its files)"
                ) from None
        make_folder(out)
        for name in names:
            os.replace(tmp / name, out / name)
    except OSError as e:
        raise named(e, out) from None
