"""Atomic writes and whole output sets.

Single files: :func:`atomic_path` writes to a hidden temporary file beside the target and
renames it into place, so a failed write never leaves half a file.

Output sets: :func:`output_set` makes every file a command writes into ``--out`` appear
together or not at all. While it is active, :func:`atomic_path` targets inside that folder
are *staged*: written to their hidden temporary files but renamed into place only when the
whole set is complete (the commit, a few renames recorded in a journal first, so a run
killed in the middle of it is finished by the next run). A failure or Ctrl-C removes the
staged files and any folder the run created, leaving the previous set untouched. A lock
file beside ``--out`` refuses a second concurrent run on the same folder, and leftovers of
killed runs (hidden ``.tmp`` files) are removed by the next run.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import re
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

from catalog.errors import OutputError

#: Temporary files of :func:`atomic_path`: ``.<stem>.<random>.tmp<suffix>``.
_TMP_RE = re.compile(r"^\..*\.[A-Za-z0-9_]{8}\.tmp(\.[^/]*)?$")
_JOURNAL = ".pointcal-commit.json"
#: The files of the last committed set of a folder (relative paths), kept beside the folder
#: like its lock, so that the next set can remove the members it does not write again: a
#: folder never mixes two runs' files.
_MANIFEST = ".pointcal-set.json"
_active: list[OutputSet] = []
_active_lock = threading.Lock()


def ensure_writable_dir(path: str | os.PathLike) -> Path:
    """Create ``path`` if needed and check that files can be written in it.

    Folders created while an :func:`output_set` is active are removed again when the set
    fails (if they are still empty).

    Raises
    ------
    OutputError
        If the folder cannot be created or is not writable.
    """
    p = Path(path)
    created = _missing_ancestors(p)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"output folder {p}: exists and is not a folder") from None
    except OSError as exc:
        raise OutputError(f"output folder {p}: cannot be created ({exc.strerror})") from None
    if not p.is_dir():
        raise OutputError(f"output folder {p}: exists and is not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {p}: not writable")
    # (also in a folder whose files land at once, e.g. a run's catalogue: a folder the
    # run made and left empty is removed when the run fails; its files stay)
    s = _owner(p, creating=True)
    if s is not None:
        s._created.extend(created)
    return p


def check_out_dir(path: str | os.PathLike) -> None:
    """Fail before a (possibly long) run when ``path`` cannot be an output folder.

    Nothing is created here (a failed run must not leave an empty folder behind): an
    existing folder must be writable; for a new one, its nearest existing ancestor must be
    a writable folder.

    Raises
    ------
    OutputError
        Naming the folder and, for a new one, the ancestor that is a file or not writable.
    """
    p = Path(path)
    if p.exists():
        ensure_writable_dir(p)
        return
    anc = p.absolute().parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"output folder {p}: cannot be created ({anc} is not a folder)")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {p}: cannot be created ({anc} is not writable)")


def _missing_ancestors(p: Path) -> list[Path]:
    out = []
    q = p.absolute()
    while not q.exists() and q != q.parent:
        out.append(q)
        q = q.parent
    return out


def _owner(target: Path, *, creating: bool = False) -> OutputSet | None:
    """The innermost active output set whose folder holds ``target``.

    None for a target in one of the set's ``immediate`` folders (written in place), unless
    ``creating``: a folder made there is still the set's to remove if the run fails.
    """
    t = target.absolute()
    with _active_lock:
        for s in reversed(_active):
            if s.out == t or s.out in t.parents:
                if (
                    not creating
                    and s.immediate
                    and any(d == t or d in t.parents for d in s.immediate)
                ):
                    return None
                return s
    return None


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left untouched, so a
    failed write never leaves a half-written output behind. Inside an active
    :func:`output_set` the rename waits for the end of the set.

    Examples
    --------
    >>> with atomic_path("out.csv") as tmp:  # doctest: +SKIP
    ...     table.write(tmp, format="ascii.csv")
    """
    target = Path(path)
    ensure_writable_dir(target.parent)
    # Keep the suffix: several writers (astropy, pyarrow) choose the format from it.
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent
        )
    except OSError as exc:
        raise OutputError(f"{target}: cannot be written ({exc.strerror})") from None
    os.close(fd)
    tmp = Path(tmp_name)
    tmp.unlink()  # writers that refuse to overwrite (astropy FITS) must find no file
    try:
        yield tmp
        s = _owner(target)
        if s is not None:
            s._stage(tmp, target)
        else:
            os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically and return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks (the checksum kept beside a cached file)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ---------------------------------------------------------------------------- output sets
def _held_by_another(lock: Path) -> str | None:
    """None when no run holds ``lock``; else `` (pid N)`` (or ``""``) naming the holder."""
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:  # no lock file: nobody holds it
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        holder = os.read(fd, 200).decode("utf-8", "replace").strip()
        return f" ({holder})" if holder else ""
    finally:
        os.close(fd)
    return None


class OutputSet:
    """The files of one command's run into one folder (see :func:`output_set`)."""

    def __init__(self, out: Path, immediate: Iterable[str] = (), defer: bool = True):
        # (normalised: "../reports" and its absolute spelling are one folder)
        self.out = Path(os.path.normpath(Path(out).absolute()))
        self.immediate = tuple(self.out / d for d in immediate) if defer else (self.out,)
        self._pending: dict[Path, Path] = {}  # target -> staged temporary file
        self._created: list[Path] = []
        self._lock_fd: int | None = None
        self._lock_path = self.out.parent / f".{self.out.name}.pointcal-lock"
        self._manifest = self.out.parent / f".{self.out.name}{_MANIFEST}"

    def _stage(self, tmp: Path, target: Path) -> None:
        old = self._pending.pop(target.absolute(), None)
        if old is not None:
            with contextlib.suppress(FileNotFoundError):
                old.unlink()
        self._pending[target.absolute()] = tmp

    def staged(self, target: str | os.PathLike) -> Path:
        """Where ``target`` can be read before the commit (its staged file, or itself)."""
        t = Path(target).absolute()
        return self._pending.get(t, Path(target))

    # -- lock -----------------------------------------------------------------------
    def _acquire(self) -> None:
        check_out_dir(self.out)  # (a file in the way is named as such, before any mkdir)
        created = _missing_ancestors(self.out.parent)
        try:
            self.out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(
                f"output folder {self.out}: cannot be created ({exc.strerror})"
            ) from None
        self._created.extend(created)
        while True:
            try:
                fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise OutputError(
                    f"output folder {self.out}: cannot create the lock file {self._lock_path} "
                    f"({exc.strerror})"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                try:
                    holder = os.read(fd, 200).decode("utf-8", "replace").strip()
                finally:
                    os.close(fd)
                who = f" ({holder})" if holder else ""
                raise OutputError(
                    f"output folder {self.out}: in use by another pointcal run{who}; "
                    "expected one run per --out: wait for it to finish or choose another --out"
                ) from None
            # The previous holder may have removed the file after we opened it: retry on
            # the file that is there now.
            try:
                same = os.fstat(fd).st_ino == os.stat(self._lock_path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()}".encode())
        self._lock_fd = fd
        try:
            self._refuse_locked_ancestor()
            self._refuse_locked_descendant()
        except BaseException:
            self._release()
            raise

    def _refuse_locked_ancestor(self) -> None:
        """A run writing into a parent folder (``run --out reports``) owns its sub-folders
        too (``reports/ecliptic``): refuse to write there at the same time."""
        with _active_lock:
            ours = {s.out for s in _active}  # this run's own folders (run: reports + catalogs)
        for anc in self.out.parents:
            if anc == anc.parent or anc in ours:
                continue
            who = _held_by_another(anc.parent / f".{anc.name}.pointcal-lock")
            if who is not None:
                raise OutputError(
                    f"output folder {self.out}: inside {anc}, which another pointcal run is "
                    f"writing{who}; expected one run per folder: wait for it to finish or "
                    "choose another --out"
                )

    def _refuse_locked_descendant(self) -> None:
        """A run into a sub-folder (``plan weekly --out reports/ecliptic``) owns it: a run
        into a parent folder (``run --out reports``) waits for it, as the reverse does."""
        if not self.out.is_dir():
            return
        with _active_lock:
            ours = {s._lock_path for s in _active}  # this run's own sub-folders
        for root, _dirs, files in os.walk(self.out):
            for f in files:
                lock = Path(root) / f
                if not (f.startswith(".") and f.endswith(".pointcal-lock")) or lock in ours:
                    continue
                who = _held_by_another(lock)
                if who is not None:
                    sub = Path(root) / f[1 : -len(".pointcal-lock")]
                    raise OutputError(
                        f"output folder {self.out}: another pointcal run is writing {sub} "
                        f"inside it{who}; expected one run per folder: wait for it to finish "
                        "or choose another --out"
                    )

    def _release(self) -> None:
        if self._lock_fd is None:
            return
        with contextlib.suppress(OSError):
            self._lock_path.unlink()
        os.close(self._lock_fd)
        self._lock_fd = None

    # -- leftovers of killed runs ---------------------------------------------------
    def _recover(self) -> None:
        if not self.out.is_dir():
            return
        journal = self.out / _JOURNAL
        if journal.is_file():
            # A run was killed while committing: finish its renames (its set is complete),
            # remove what its set replaced and record its members, as its commit would have.
            # The journal is data, not trusted: only paths inside this folder are followed
            # (a folder copied elsewhere, or a journal written by hand, touches nothing else).
            try:
                doc = json.loads(journal.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                doc = []
            if isinstance(doc, dict):
                pairs, members, stale = (
                    doc.get("pairs", []),
                    doc.get("members"),
                    doc.get("stale", []),
                )
            else:  # (a journal of an earlier version: absolute pairs only)
                pairs, members, stale = doc if isinstance(doc, list) else [], None, []
            for pair in pairs if isinstance(pairs, list) else []:
                if not (isinstance(pair, list | tuple) and len(pair) == 2):
                    continue
                tmp, target = self._inside(pair[0]), self._inside(pair[1])
                if tmp is not None and target is not None and tmp.is_file():
                    with contextlib.suppress(OSError):
                        os.replace(tmp, target)
            for rel in stale if isinstance(stale, list) else []:
                old = self._inside(rel)
                if old is not None and old.is_file():
                    with contextlib.suppress(OSError):
                        old.unlink()
            if isinstance(members, list) and all(self._inside(m) for m in members):
                self._write_manifest(members)
            with contextlib.suppress(OSError):
                journal.unlink()
        for root, _dirs, files in os.walk(self.out):
            for f in files:
                if _TMP_RE.match(f):
                    with contextlib.suppress(OSError):
                        os.unlink(os.path.join(root, f))

    def _inside(self, path) -> Path | None:
        """``path`` (relative to the folder, or absolute) when it lies inside the folder,
        else None."""
        if not isinstance(path, str) or not path:
            return None
        p = Path(path)
        if not p.is_absolute():
            if os.pardir in p.parts:
                return None
            p = self.out / p
        q = Path(os.path.normpath(p.absolute()))
        try:
            q.relative_to(self.out)
            # (with symlinks followed: a linked sub-folder may lead anywhere)
            Path(os.path.realpath(q)).relative_to(os.path.realpath(self.out))
        except ValueError:
            return None
        return q if q != self.out else None

    # -- end ------------------------------------------------------------------------
    def _members(self) -> list[str]:
        """Relative paths of the staged files that belong to the set (not immediate ones)."""
        out = []
        for t in self._pending:
            rel = os.path.relpath(t, self.out)
            if rel.startswith(os.pardir) or any(d == t or d in t.parents for d in self.immediate):
                continue
            out.append(rel)
        return sorted(out)

    def _previous_members(self) -> list[str]:
        try:
            prev = json.loads(self._manifest.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return []
        if not isinstance(prev, list):
            return []
        # only plain relative paths inside the folder (the manifest is data, not trusted)
        return [r for r in prev if isinstance(r, str) and r and not os.path.isabs(r)
                and os.pardir not in Path(r).parts]  # fmt: skip

    def _commit(self) -> None:
        if not self._pending:
            return
        members = self._members()
        stale = sorted(set(self._previous_members()) - set(members))
        pairs = [(str(tmp), str(t)) for t, tmp in self._pending.items()]
        self._refuse_unreplaceable()
        journal = self.out / _JOURNAL
        # (paths relative to the folder: the journal of a folder copied elsewhere names
        # that folder's files, not the original's)
        doc = {
            "pairs": [
                [os.path.relpath(a, self.out), os.path.relpath(b, self.out)] for a, b in pairs
            ],
            "members": members,
            "stale": stale,
        }
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            jtmp = self.out / f".{_JOURNAL}.{os.getpid()}"
            jtmp.write_text(json.dumps(doc), encoding="utf-8")
            os.replace(jtmp, journal)
        except OSError as exc:
            raise OutputError(
                f"output folder {self.out}: cannot write ({exc.strerror}); the previous "
                "output set is untouched"
            ) from None
        with _signals_held():  # (the renames through to the journal's removal, whole)
            self._rename_all(pairs)
            self._pending.clear()
            # Members of the previous set that this run did not write (e.g. a report.html
            # after a run with --no-report) would describe another run: removed.
            for rel in stale:
                with contextlib.suppress(OSError):
                    (self.out / rel).unlink()
            if members:
                self._write_manifest(members)
            with contextlib.suppress(OSError):
                journal.unlink()

    def _write_manifest(self, members: list[str]) -> None:
        """Record the set's files beside the folder (atomically; best effort)."""
        with contextlib.suppress(OSError):
            mtmp = self._manifest.with_name(f"{self._manifest.name}.{os.getpid()}")
            mtmp.write_text(json.dumps(members), encoding="utf-8")
            os.replace(mtmp, self._manifest)

    def _rename_all(self, pairs) -> None:
        for i, (tmp, target) in enumerate(pairs):
            try:
                os.replace(tmp, target)
            except OSError as exc:
                # Past the journal the set can only go forward: the files not yet renamed
                # stay with the journal, and the next run into this folder finishes it.
                self._pending.clear()
                left = ", ".join(os.path.relpath(t, self.out) for _, t in pairs[i:])
                raise OutputError(
                    f"{target}: cannot be replaced ({exc.strerror}); the output set in "
                    f"{self.out} is incomplete: {left} not yet in place (kept, with the "
                    "journal); the next pointcal run into this folder completes it"
                ) from None

    def _refuse_unreplaceable(self) -> None:
        """Before any rename: every target must be a file (or absent) in a writable folder,
        so that a set is refused whole rather than half replaced."""
        for t in self._pending:
            if t.is_dir() and not t.is_symlink():
                raise OutputError(
                    f"{t}: is a folder; expected a file (or nothing) there: remove or rename "
                    "it; the previous output set is untouched"
                )
            if not os.access(t.parent, os.W_OK | os.X_OK):
                raise OutputError(
                    f"{t.parent}: not writable, so {t.name} cannot be replaced; the previous "
                    "output set is untouched"
                )

    def _abort(self) -> None:
        for tmp in self._pending.values():
            with contextlib.suppress(OSError):
                tmp.unlink()
        self._pending.clear()

    def _remove_created(self) -> None:
        # deepest first; only folders this run created and left empty
        for d in sorted(set(self._created), key=lambda p: len(p.parts), reverse=True):
            with contextlib.suppress(OSError):
                d.rmdir()


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Ctrl-C and SIGTERM wait until the block ends (a commit's renames, milliseconds):
    interrupted half-way, a set would be half old, half new.  The signals that arrive are
    handed to the handlers they would have reached, once the block is done."""
    import signal  # noqa: PLC0415

    if threading.current_thread() is not threading.main_thread():
        yield  # (handlers can only be set from the main thread, which runs them)
        return
    got: list = []
    saved = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        saved[sig] = signal.getsignal(sig)
        signal.signal(sig, lambda signum, frame: got.append((signum, frame)))
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        if got:
            signum, frame = got[0]
            handler = saved[signum]
            if callable(handler):
                handler(signum, frame)  # (Ctrl-C: KeyboardInterrupt, raised here)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), signum)


@contextlib.contextmanager
def output_set(
    out: str | os.PathLike,
    *,
    immediate: Iterable[str] = (),
    defer: bool = True,
    within: bool = False,
) -> Iterator[OutputSet]:
    """Make the files written into ``out`` appear together, or not at all.

    Parameters
    ----------
    out : path-like
        The output folder (``--out``).
    immediate : iterable of str
        Sub-folders whose files are renamed into place at once (e.g. the part files of a
        resumable sweep, which must survive an interrupted run).
    defer : bool
        False: only lock the folder and clean leftovers; files are renamed into place as
        they are written (for a folder the same run reads back, e.g. a catalogue it builds
        and then plans with; each of its writers already writes a whole set).
    within : bool
        A set inside a set this run already holds on the same folder (a catalogue built
        as one set into a folder written in place): it shares that set's lock. Without it
        (the default) the folder counts as in use.

    Raises
    ------
    OutputError
        When another run holds the folder (its lock file beside ``out``), or the folder
        cannot be written.

    Examples
    --------
    >>> with output_set("reports/ecliptic"):  # doctest: +SKIP
    ...     atomic_write_text("reports/ecliptic/summary.json", "{}")
    """
    s = OutputSet(Path(out), immediate, defer)
    with _active_lock:
        # a set inside a set of this run on the same folder (run's catalogue, written in
        # place, built as one set): the outer set holds the lock and has cleaned the folder
        outer = [a for a in _active if a.out == s.out]
        nested = within and bool(outer)
        if nested and outer[-1].immediate != (s.out,):
            # inside a deferred set the inner set's manifest would make the outer set's
            # commit remove the inner set's files: only a set written in place can hold one
            raise OutputError(
                f"output folder {s.out}: a set within a deferred set of the same folder; "
                "expected the outer set with defer=False"
            )
    if not nested:
        s._acquire()
    failed = True
    try:
        if not nested:
            s._recover()
        with _active_lock:
            _active.append(s)
        try:
            yield s
            s._commit()
            failed = False
        except BaseException:
            s._abort()
            raise
        finally:
            with _active_lock:
                _active.remove(s)
    finally:
        if not nested:
            s._release()
        if failed:
            s._remove_created()
