"""The platform of an FMU's binary and the C compiler that builds it."""

from __future__ import annotations

import os
import platform
import shlex
import shutil
import struct
from collections.abc import Sequence
from pathlib import Path

from airspring.fmu.variables import FmuError

__all__ = ["compile_command", "find_c_compiler", "fmi_platform"]


def fmi_platform() -> tuple[str, str]:
    """The FMI 2.0 binaries folder and shared-library extension of this machine.

    Returns
    -------
    (str, str)
        For example ``("linux64", ".so")``, ``("darwin64", ".dylib")`` or
        ``("win64", ".dll")``.

    Raises
    ------
    FmuError
        On an operating system FMI 2.0 names no folder for.
    """
    bits = "64" if struct.calcsize("P") == 8 else "32"
    system = platform.system()
    if system == "Linux":
        return f"linux{bits}", ".so"
    if system == "Darwin":
        return f"darwin{bits}", ".dylib"
    if system == "Windows" or system.startswith(("CYGWIN", "MSYS", "MINGW")):
        return f"win{bits}", ".dll"
    raise FmuError(f"FMI 2.0 defines no binaries folder for the operating system {system!r}")


def find_c_compiler(compiler: str | os.PathLike[str] | Sequence[str] | None = None) -> list[str]:
    """The C compiler command: ``compiler``, else ``$CC``, else ``cc``, ``gcc`` or ``clang`` on PATH.

    Parameters
    ----------
    compiler : str, path or sequence of str, optional
        A program name or path, possibly with options (``"gcc -m64"``), or the
        command as a list.

    Returns
    -------
    list of str
        The command, its first element resolved to a full path.

    Raises
    ------
    FmuError
        If the named compiler does not exist, or if none is given and none is on PATH.
    """
    if compiler is not None:
        source = "the compiler argument"
        words = [str(compiler)] if isinstance(compiler, os.PathLike) else compiler
    elif os.environ.get("CC", "").strip():
        source = "the CC environment variable"
        words = os.environ["CC"]
    else:
        for name in ("cc", "gcc", "clang"):
            found = shutil.which(name)
            if found:
                return [found]
        raise FmuError(
            "no C compiler found: none of cc, gcc, clang is on PATH. Install one (Debian/Ubuntu: "
            "'apt-get install gcc'; macOS: 'xcode-select --install'; Windows: MinGW-w64), set the CC "
            "environment variable, or pass compiler=..."
        )
    if isinstance(words, str):
        words = shlex.split(words, posix=os.name != "nt")
    words = [str(word) for word in words]
    if not words or not words[0]:
        raise FmuError(f"the C compiler from {source} is empty")
    found = shutil.which(words[0])
    if found is None:
        raise FmuError(
            f"C compiler {words[0]!r} (from {source}) was not found: install it, fix the path, or unset CC "
            "to use cc/gcc/clang from PATH"
        )
    return [found, *words[1:]]


def compile_command(compiler: list[str], sources: Path, library: Path, c_files: Sequence[str]) -> list[str]:
    name = Path(compiler[0]).name.lower()
    files = [str(sources / f) for f in c_files]
    if name in ("cl", "cl.exe", "clang-cl", "clang-cl.exe"):  # MSVC-style command line
        return [*compiler, "/nologo", "/O2", "/LD", f"/I{sources}", *files, f"/Fe{library}"]
    command = [*compiler, "-shared", "-O2", "-fvisibility=hidden", "-I", str(sources), "-o", str(library), *files]
    if platform.system() != "Windows":
        command.insert(len(compiler) + 1, "-fPIC")
    return [*command, "-lm"]
