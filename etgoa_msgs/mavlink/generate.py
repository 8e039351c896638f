"""Regenerate etgoa.py from etgoa.xml with pymavlink's mavgen (run: python -m etgoa_msgs.mavlink.generate).

mavgen resolves <include> relative to the including file, so the XML is generated in a
scratch directory next to copies of the ArduPilot dialect files pymavlink ships; the
generated module is committed, so users never need mavgen.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    import pymavlink.dialects.v20 as shipped
    from pymavlink.generator import mavgen, mavparse

    with tempfile.TemporaryDirectory() as tmp:
        for xml in Path(shipped.__file__).parent.glob("*.xml"):
            shutil.copy(xml, tmp)
        shutil.copy(HERE / "etgoa.xml", tmp)
        opts = mavgen.Opts(str(Path(tmp) / "etgoa"), wire_protocol=mavparse.PROTOCOL_2_0, language="Python3")
        if not mavgen.mavgen(opts, [str(Path(tmp) / "etgoa.xml")]):
            return 1
        shutil.copy(Path(tmp) / "etgoa.py", HERE / "etgoa.py")
    print(f"wrote {HERE / 'etgoa.py'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
