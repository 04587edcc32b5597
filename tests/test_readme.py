"""The README: its Python quick start runs as written, its two set-up commands and
its one results block are there, and its links point at files of the repository."""

import os
import re
import subprocess
import sys

import envs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
README = os.path.join(ROOT, "README.md")
MAIN_JOB = "pip install -c requirements/constraints.txt -e . && python -m jaxirl.train"
TESTS = 'pip install -c requirements/constraints.txt -e ".[test]" && python -m pytest -q'
START, END = "<!-- results:start -->", "<!-- results:end -->"


def _text() -> str:
    with open(README, encoding="utf-8") as f:
        return f.read()


def test_the_python_quick_start_runs_as_written(tmp_path):
    blocks = re.findall(r"^```python\n(.*?)^```", _text(), re.MULTILINE | re.DOTALL)
    assert blocks, "the README has no Python quick start"
    env = dict(os.environ, JAXIRL_CACHE=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")]))
    if os.environ.get("JAXIRL_COMPILE_CACHE", "1").lower() not in ("0", "false", "no",
                                                                    "off"):
        env.setdefault("JAX_COMPILATION_CACHE_DIR", envs.compile_cache_dir())
    for i, code in enumerate(blocks):
        script = tmp_path / f"readme_{i}.py"
        script.write_text(code)  # as written: nothing defined or imported beforehand
        p = subprocess.run([sys.executable, str(script)], check=False, cwd=tmp_path,
                           env=env, capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, f"README block {i} failed:\n{p.stdout}\n{p.stderr}"


def test_the_two_set_up_commands_are_there():
    lines = [line.split("#")[0].strip() for line in _text().splitlines()]
    assert MAIN_JOB in lines and TESTS in lines


def test_one_results_block_between_the_markers():
    lines = [line.strip() for line in _text().splitlines()]
    assert lines.count(START) == 1 and lines.count(END) == 1
    assert lines.index(START) < lines.index(END)


def test_the_readme_stays_short():
    # user documentation and one headline table; the rest is in docs/ and CHANGELOG.md
    assert len(_text().splitlines()) <= 250


def test_links_point_at_files_of_the_repository():
    text = _text()
    assert "METHOD.md" not in text and "../" not in text
    targets = re.findall(r"\]\(([^)]+)\)", text)
    assert any(t.startswith("docs/") for t in targets)
    for target in targets:
        if "://" in target:
            continue
        path = os.path.normpath(os.path.join(ROOT, target.split("#")[0]))
        assert path.startswith(ROOT + os.sep) and os.path.exists(path), target
