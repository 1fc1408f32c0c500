"""scripts/vcan/check_junit.py: the vcan stage passes only when every test collected on the host passed.

The junit files here are pytest's own (a tiny suite run in a subprocess) or written by hand in the
same shape; the expected-test lists are pytest's own ``--collect-only -q`` output.
"""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts" / "vcan"))
import check_junit  # noqa: E402  (a script, not a package: imported from its folder)

SCRIPT = REPO / "scripts" / "vcan" / "check_junit.py"

SUITE = """
import pytest

def test_pass():
    pass

def test_skip():
    pytest.skip("no vcan here")

def test_fail():
    assert False

@pytest.mark.parametrize("p", ["a::b", "c d"])
def test_param(p):
    pass

class TestGroup:
    def test_member(self):
        pass

@pytest.fixture
def broken_teardown():
    yield
    raise RuntimeError("teardown broke")

def test_teardown_error(broken_teardown):
    pass
"""


def _pytest(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


@pytest.fixture(scope="module")
def real_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """pytest's own collect-only output and junit.xml for SUITE (in a sub-folder, as tests/vcan is)."""
    root = tmp_path_factory.mktemp("suite")
    (root / "pyproject.toml").write_text("[tool.pytest.ini_options]\n")
    (root / "sub").mkdir()
    (root / "sub" / "test_suite.py").write_text(SUITE)
    collected = _pytest(root, "--collect-only", "-q", "sub")
    assert collected.returncode == 0, collected.stdout + collected.stderr
    expected = root / "expected.txt"
    expected.write_text(collected.stdout)
    _pytest(root, f"--junitxml={root / 'junit.xml'}", "sub")
    return expected, root / "junit.xml"


def _subset(run: tuple[Path, Path], *names: str) -> tuple[list[str], Path]:
    """The collected ids and pytest's junit testcases, both restricted to the test functions ``names``."""
    expected, junit = run

    def kept(name: str) -> bool:
        return name.partition("[")[0] in names

    ids = [i for i in check_junit.parse_collected(expected.read_text()) if kept(check_junit.junit_key(i)[1])]
    tree = ET.parse(junit)
    for suite in tree.getroot().iter("testsuite"):
        for case in list(suite):
            if case.tag == "testcase" and not kept(case.get("name", "")):
                suite.remove(case)
    out = junit.with_name("_".join(names) + ".xml")
    tree.write(out)
    return ids, out


def test_parse_collected_reads_pytests_own_output(real_run: tuple[Path, Path]) -> None:
    expected, _ = real_run
    ids = check_junit.parse_collected(expected.read_text())
    assert ids == [
        "sub/test_suite.py::test_pass",
        "sub/test_suite.py::test_skip",
        "sub/test_suite.py::test_fail",
        "sub/test_suite.py::test_param[a::b]",
        "sub/test_suite.py::test_param[c d]",
        "sub/test_suite.py::TestGroup::test_member",
        "sub/test_suite.py::test_teardown_error",
    ]


def test_junit_keys_are_the_names_pytest_writes(real_run: tuple[Path, Path]) -> None:
    expected, junit = real_run
    keys = {check_junit.junit_key(i) for i in check_junit.parse_collected(expected.read_text())}
    got = check_junit.read_junit(junit)
    assert keys == got.passed | got.skipped | got.failed
    assert got.passed == {
        ("sub.test_suite", "test_pass"),
        ("sub.test_suite", "test_param[a::b]"),
        ("sub.test_suite", "test_param[c d]"),
        ("sub.test_suite.TestGroup", "test_member"),
    }
    assert got.skipped == {("sub.test_suite", "test_skip")}
    # A test that passed but whose teardown raised is a failure, not a pass.
    assert got.failed == {("sub.test_suite", "test_fail"), ("sub.test_suite", "test_teardown_error")}


def test_all_passed_is_the_only_pass(real_run: tuple[Path, Path]) -> None:
    ids, junit = _subset(real_run, "test_pass", "test_param", "test_member")
    ok, line = check_junit.verdict(ids, junit, allow_skips=False)
    assert ok, line
    assert line == "vcan: junit: 4 of 4 expected vcan tests passed"


@pytest.mark.parametrize("allow_skips", [False, True])
def test_a_failure_or_a_teardown_error_fails(real_run: tuple[Path, Path], allow_skips: bool) -> None:
    for bad in ("test_fail", "test_teardown_error"):
        ids, junit = _subset(real_run, "test_pass", bad)
        ok, line = check_junit.verdict(ids, junit, allow_skips)
        assert not ok
        assert line.startswith("vcan: error: junit: 1 of 2 expected vcan tests passed (failed: ")
        assert bad in line


def test_a_skip_fails_unless_skips_are_allowed(real_run: tuple[Path, Path]) -> None:
    ids, junit = _subset(real_run, "test_pass", "test_skip")
    ok, line = check_junit.verdict(ids, junit, allow_skips=False)
    assert not ok
    assert line == ("vcan: error: junit: 1 of 2 expected vcan tests passed (skipped: sub/test_suite.py::test_skip)")
    ok, line = check_junit.verdict(ids, junit, allow_skips=True)
    assert ok
    assert line == "vcan: junit: 1 of 2 expected vcan tests passed, 1 skipped"


def test_the_whole_mixed_run_fails_naming_each_kind(real_run: tuple[Path, Path]) -> None:
    expected, junit = real_run
    ok, line = check_junit.verdict(check_junit.parse_collected(expected.read_text()), junit, allow_skips=False)
    assert not ok
    assert line == (
        "vcan: error: junit: 4 of 7 expected vcan tests passed (failed: sub/test_suite.py::test_fail, "
        "sub/test_suite.py::test_teardown_error; skipped: sub/test_suite.py::test_skip)"
    )


def _junit(path: Path, *cases: str) -> Path:
    path.write_text(
        f'<?xml version="1.0"?><testsuites><testsuite name="pytest">{"".join(cases)}</testsuite></testsuites>'
    )
    return path


PASS_A = '<testcase classname="tests.vcan.test_a" name="test_one" time="0.1"/>'
PASS_B = '<testcase classname="tests.vcan.test_a" name="test_two" time="0.1"/>'
IDS = ["tests/vcan/test_a.py::test_one", "tests/vcan/test_a.py::test_two"]


def test_a_test_missing_from_the_junit_fails(tmp_path: Path) -> None:
    ok, line = check_junit.verdict(IDS, _junit(tmp_path / "j.xml", PASS_A), allow_skips=True)
    assert not ok
    assert line == "vcan: error: junit: 1 of 2 expected vcan tests passed (not run: tests/vcan/test_a.py::test_two)"


def test_a_test_the_host_did_not_collect_fails(tmp_path: Path) -> None:
    ok, line = check_junit.verdict(IDS[:1], _junit(tmp_path / "j.xml", PASS_A, PASS_B), allow_skips=False)
    assert not ok
    assert "1 of 1 expected vcan tests passed (not collected on the host: tests.vcan.test_a::test_two)" in line


def test_two_passes_of_two(tmp_path: Path) -> None:
    ok, line = check_junit.verdict(IDS, _junit(tmp_path / "j.xml", PASS_B, PASS_A), allow_skips=False)
    assert ok and line == "vcan: junit: 2 of 2 expected vcan tests passed"


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (None, "missing"),
        ("<testsuites><testsuite>", "is not readable junit XML"),
        ("", "is not readable junit XML"),
    ],
)
def test_a_missing_or_broken_junit_fails(tmp_path: Path, content: str | None, reason: str) -> None:
    junit = tmp_path / "junit.xml"
    if content is not None:
        junit.write_text(content)
    ok, line = check_junit.verdict(IDS, junit, allow_skips=True)
    assert not ok
    assert line.startswith(f"vcan: error: junit {junit} {reason}")
    assert line.endswith("no evidence that the 2 vcan tests ran") and "\n" not in line


def test_nothing_collected_fails(tmp_path: Path) -> None:
    ok, line = check_junit.verdict([], _junit(tmp_path / "j.xml"), allow_skips=True)
    assert not ok and "collected no vcan tests" in line


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=60, check=False)


def test_cli_exit_codes_and_one_line(tmp_path: Path) -> None:
    expected = tmp_path / "expected.txt"
    expected.write_text("\n".join(IDS) + "\n\n2 tests collected in 0.01s\n")
    good = _cli("--expected", str(expected), str(_junit(tmp_path / "good.xml", PASS_A, PASS_B)))
    assert (good.returncode, good.stdout, good.stderr) == (0, "vcan: junit: 2 of 2 expected vcan tests passed\n", "")
    bad = _cli("--expected", str(expected), str(_junit(tmp_path / "bad.xml", PASS_A)))
    assert bad.returncode == 1 and bad.stderr == ""
    assert bad.stdout.count("\n") == 1 and bad.stdout.startswith("vcan: error: junit: 1 of 2")
    unreadable = _cli("--expected", str(tmp_path / "nope.txt"), str(tmp_path / "good.xml"))
    assert unreadable.returncode == 2 and unreadable.stdout == ""
    assert unreadable.stderr.startswith("error: cannot read ") and unreadable.stderr.count("\n") == 1
    usage = _cli(str(tmp_path / "good.xml"))  # --expected is required
    assert usage.returncode == 2 and "Traceback" not in usage.stderr
