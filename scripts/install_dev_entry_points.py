"""Put the source tree on a venv's import path and write its `tessera` console script.

This is what `pip install -e .` does, minus the wheel build: the C++ core is built by the
Makefile's incremental CMake step instead.
"""

import sys
import sysconfig
from pathlib import Path

repo = Path(__file__).resolve().parents[1]
venv = Path(sys.argv[1]).resolve()
purelib = Path(sysconfig.get_paths(vars={"base": str(venv), "platbase": str(venv)})["purelib"])
purelib.mkdir(parents=True, exist_ok=True)
(purelib / "tessera-dev.pth").write_text(f"{repo}\n")

script = venv / "bin" / "tessera"
script.write_text(
    f"#!{venv / 'bin' / 'python'}\n"
    "import sys\n"
    "from renderer.cli.main import main\n"
    "sys.exit(main())\n"
)
script.chmod(0o755)
