"""The render child's second wall: OS-level confinement with Linux Landlock.

The first wall is renderer/sandbox.py, which checks every path the renderer opens
against the job's roots. This one does not trust the renderer: once the render child
knows its job (its first `open`), it asks the kernel to restrict it, for the rest of its
life, to

- read (and map, and execute) the job's roots, the Python installation and every
  folder an imported module or a mapped library came from, the system library folders
  (/usr, /lib, /lib64), a few system files libraries read (/etc/ld.so.cache,
  /etc/localtime), its own /proc entry (not its parent's: the worker's environment),
  CPU topology under /sys, and /dev/null, /dev/zero, /dev/urandom;
- write only its output folder and a private temporary folder (TMPDIR);
- make no TCP connection and bind no TCP port (Landlock ABI 4 and later);
- signal no process outside itself and reach no abstract Unix socket (ABI 6 and later).

A USD parser exploit in the child then still cannot read /etc, another job's bundle, the
worker's cache of other bundles or its token, nor send anything over the network.

Landlock needs Linux 5.13 or later built with it enabled (`lsm=...,landlock`); where it
is missing `confine` changes nothing and says why, and the worker writes that into the
task log. Rights the running kernel's ABI does not know are simply not restricted (for
example file truncation before ABI 3): `Confinement.abi` says which ABI applied.
The syscalls are made through ctypes (no dependency): landlock_create_ruleset (444),
landlock_add_rule (445), landlock_restrict_self (446) on every Linux architecture.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field

_SYS_CREATE_RULESET, _SYS_ADD_RULE, _SYS_RESTRICT_SELF = 444, 445, 446
_CREATE_RULESET_VERSION = 1 << 0
_RULE_PATH_BENEATH = 1
_PR_SET_NO_NEW_PRIVS = 38

# LANDLOCK_ACCESS_FS_* (include/uapi/linux/landlock.h), with the ABI that added them.
EXECUTE, WRITE_FILE, READ_FILE, READ_DIR = 1 << 0, 1 << 1, 1 << 2, 1 << 3
REMOVE_DIR, REMOVE_FILE, MAKE_CHAR, MAKE_DIR = 1 << 4, 1 << 5, 1 << 6, 1 << 7
MAKE_REG, MAKE_SOCK, MAKE_FIFO, MAKE_BLOCK, MAKE_SYM = 1 << 8, 1 << 9, 1 << 10, 1 << 11, 1 << 12
REFER, TRUNCATE, IOCTL_DEV = 1 << 13, 1 << 14, 1 << 15  # ABI 2, 3, 5
_FS_BY_ABI = {1: (1 << 13) - 1, 2: (1 << 14) - 1, 3: (1 << 15) - 1, 4: (1 << 15) - 1, 5: (1 << 16) - 1}
_NET_BIND_TCP, _NET_CONNECT_TCP = 1 << 0, 1 << 1  # ABI 4
_SCOPE_ABSTRACT_UNIX_SOCKET, _SCOPE_SIGNAL = 1 << 0, 1 << 1  # ABI 6
_FILE_RIGHTS = EXECUTE | WRITE_FILE | READ_FILE | TRUNCATE | IOCTL_DEV  # what a rule on a file may carry

READ = READ_FILE | READ_DIR | EXECUTE
WRITE = READ | WRITE_FILE | REMOVE_DIR | REMOVE_FILE | MAKE_DIR | MAKE_REG | REFER | TRUNCATE

# Read-only beyond the job's roots and the interpreter's own folders.
SYSTEM_READ = ("/usr", "/lib", "/lib64", "/bin", "/etc/ld.so.cache", "/etc/localtime",
               "/sys/devices/system/cpu", "/sys/fs/cgroup", "/proc/cpuinfo", "/proc/meminfo", "/proc/stat",
               "/dev/zero", "/dev/urandom", "/dev/random")
SYSTEM_WRITE = ("/dev/null",)


class _RulesetAttr(ctypes.Structure):
    _fields_ = [("handled_access_fs", ctypes.c_uint64), ("handled_access_net", ctypes.c_uint64),
                ("scoped", ctypes.c_uint64)]


class _PathBeneathAttr(ctypes.Structure):
    _pack_ = 1
    _fields_ = [("allowed_access", ctypes.c_uint64), ("parent_fd", ctypes.c_int32)]


@dataclass
class Confinement:
    """What `confine` did: `abi` 0 means not confined (`reason` says why)."""

    abi: int
    reason: str = ""
    read: list[str] = field(default_factory=list)
    write: list[str] = field(default_factory=list)

    @property
    def active(self) -> bool:
        return self.abi > 0

    def describe(self) -> str:
        """One line for the task log; names no path (docs/security.md: no paths of the
        render node in the logs)."""
        if not self.active:
            return f"not confined by the OS ({self.reason}); the asset sandbox still checks every file it opens"
        extras = ", no TCP" if self.abi >= 4 else ""
        extras += ", no signals or abstract sockets outside itself" if self.abi >= 6 else ""
        return (f"confined by Landlock ABI {self.abi}: reads its job's roots and the renderer's libraries, "
                f"writes its output folder only{extras}")


def _libc() -> ctypes.CDLL:
    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    return libc


def landlock_abi() -> tuple[int, str]:
    """(ABI version, "") where Landlock is usable, else (0, why not)."""
    if not sys.platform.startswith("linux"):
        return 0, f"Landlock is Linux-only (this is {sys.platform})"
    libc = _libc()
    abi = libc.syscall(ctypes.c_long(_SYS_CREATE_RULESET), None, ctypes.c_size_t(0),
                       ctypes.c_uint32(_CREATE_RULESET_VERSION))
    if abi < 0:
        errno = ctypes.get_errno()
        why = {38: "the kernel has no Landlock (before Linux 5.13)",
               95: "Landlock is disabled in this kernel (boot with lsm=...,landlock)"}.get(errno, os.strerror(errno))
        return 0, why
    return int(abi), ""


def interpreter_folders() -> list[str]:
    """Folders the running Python and its loaded code live in (real paths): the
    prefixes, every imported module's folder and every package's whole tree (modules of
    it imported later live there too), the folder of every mapped shared library, USD's
    plugin paths and a file-based $OCIO config's folder. Not `sys.path` as such: its
    first entry is the working folder, which can be anything (even `/`)."""
    found: set[str] = {sys.prefix, sys.base_prefix, sys.exec_prefix}
    for module in list(sys.modules.values()):
        file = getattr(module, "__file__", None)
        if isinstance(file, str) and file:
            found.add(os.path.dirname(file))
        for folder in list(getattr(module, "__path__", None) or []):
            if isinstance(folder, str):
                found.add(folder)
    try:
        with open("/proc/self/maps") as maps:
            for line in maps:
                parts = line.split(None, 5)
                name = parts[5].strip() if len(parts) == 6 else ""
                if name.startswith("/") and (name.endswith(".so") or ".so." in name):
                    found.add(os.path.dirname(name))
    except OSError:
        pass
    found.update(p for p in os.environ.get("PXR_PLUGINPATH_NAME", "").split(os.pathsep) if p)
    if os.environ.get("OCIO") and not os.environ["OCIO"].startswith("ocio://"):
        found.add(os.path.dirname(os.path.abspath(os.environ["OCIO"])))
    folders = {os.path.realpath(p) for p in found} | {os.path.abspath(p) for p in found}
    folders.discard("/")  # never the whole file system
    return outermost(folders)


def outermost(paths: Iterable[str]) -> list[str]:
    """`paths` without those inside another of them (a rule covers a whole tree)."""
    kept: list[str] = []
    for path in sorted(set(paths)):
        if not kept or not (path == kept[-1] or path.startswith(kept[-1].rstrip("/") + "/")):
            kept.append(path)
    return kept


def _add_rule(libc: ctypes.CDLL, ruleset: int, path: str, access: int, handled: int) -> bool:
    try:
        fd = os.open(path, os.O_PATH | os.O_CLOEXEC)
    except OSError:
        return False  # missing: nothing to allow
    try:
        if not os.path.isdir(path):
            access &= _FILE_RIGHTS
        attr = _PathBeneathAttr(allowed_access=access & handled, parent_fd=fd)
        done = libc.syscall(ctypes.c_long(_SYS_ADD_RULE), ctypes.c_int(ruleset), ctypes.c_int(_RULE_PATH_BENEATH),
                            ctypes.byref(attr), ctypes.c_uint32(0))
        return done == 0
    finally:
        os.close(fd)


def confine(read: Iterable[str], write: Iterable[str], *, system: list[str] | None = None) -> Confinement:
    """Restrict this process (and any child it starts) for the rest of its life: read
    `read` plus what the interpreter needs (`system`: `interpreter_folders()`, computed
    now unless given, e.g. once by a fork server for all its children), write `write`
    only. Irreversible. Returns what applied; on a kernel without Landlock nothing
    changes."""
    abi, reason = landlock_abi()
    if not abi:
        return Confinement(0, reason)
    handled_fs = _FS_BY_ABI.get(abi, (1 << 16) - 1)
    handled_net = (_NET_BIND_TCP | _NET_CONNECT_TCP) if abi >= 4 else 0
    scoped = (_SCOPE_ABSTRACT_UNIX_SOCKET | _SCOPE_SIGNAL) if abi >= 6 else 0
    attr = _RulesetAttr(handled_fs, handled_net, scoped)
    size = 24 if abi >= 6 else 16 if abi >= 4 else 8
    libc = _libc()
    ruleset = libc.syscall(ctypes.c_long(_SYS_CREATE_RULESET), ctypes.byref(attr), ctypes.c_size_t(size),
                           ctypes.c_uint32(0))
    if ruleset < 0:
        return Confinement(0, f"landlock_create_ruleset failed: {os.strerror(ctypes.get_errno())}")
    read_paths = [os.path.realpath(p) for p in read]
    write_paths = [os.path.realpath(p) for p in write]
    try:
        own = [os.path.realpath("/proc/self")]
        readable = read_paths + outermost((interpreter_folders() if system is None else system)
                                          + list(SYSTEM_READ)) + own
        for path in dict.fromkeys(readable):
            _add_rule(libc, ruleset, path, READ, handled_fs)
        for path in dict.fromkeys(write_paths + list(SYSTEM_WRITE)):
            _add_rule(libc, ruleset, path, WRITE, handled_fs)
        if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
            return Confinement(0, f"prctl(PR_SET_NO_NEW_PRIVS) failed: {os.strerror(ctypes.get_errno())}")
        if libc.syscall(ctypes.c_long(_SYS_RESTRICT_SELF), ctypes.c_int(ruleset), ctypes.c_uint32(0)) != 0:
            return Confinement(0, f"landlock_restrict_self failed: {os.strerror(ctypes.get_errno())}")
    finally:
        os.close(ruleset)
    return Confinement(abi, "", read_paths, write_paths)
