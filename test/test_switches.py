"""The environment variables the package reads: one table (twin_spec.switches), one reader
(``env``), and the README's table the same."""
import re
from pathlib import Path

import pytest

from twin_spec import switches

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("twin_runtime", "twin_numerics", "twin_spec", "aeromovel_twin", "antistall_twin")


def test_the_readme_table_lists_every_switch_with_its_default():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Environment switches"):]
    rows = re.findall(r"^\| `([A-Z_]+)` \| ([^|]+) \|", section, flags=re.M)
    assert [(n, d.strip()) for n, d in rows] == [
        (s.name, s.default or "(unset)") for s in switches.SWITCHES]


def test_no_module_of_the_package_reads_the_environment_but_through_env():
    offenders = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if path == ROOT / "twin_spec" / "switches.py":
                continue
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if re.search(r"os\.environ|getenv\(", line):
                    offenders.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_env_refuses_a_name_not_in_the_table_and_reads_one_that_is(monkeypatch):
    with pytest.raises(KeyError, match="not in twin_spec.switches.SWITCHES"):
        switches.env("PNEUMATIC_TWINS_NO_SUCH_SWITCH")
    monkeypatch.delenv("PNEUMATIC_TWINS_DEBUG", raising=False)
    assert switches.env("PNEUMATIC_TWINS_DEBUG") == "0" and not switches.flag("PNEUMATIC_TWINS_DEBUG")
    monkeypatch.setenv("PNEUMATIC_TWINS_DEBUG", "1")
    assert switches.flag("PNEUMATIC_TWINS_DEBUG")
