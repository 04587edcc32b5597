"""The documentation: it builds with warnings as errors, a broken reference fails the
build, the API reference documents every public module and every public name has a
docstring, and every Python example the pages show runs."""

import importlib
import importlib.util
import inspect
import os
import pkgutil
import re
import shutil
import subprocess
import sys

import pytest

import envs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")
EXAMPLES = os.path.join(DOCS, "examples")
# Seconds on a CPU each, but each trains PPO (compilation included, when the persistent
# compilation cache is cold: about a minute).
SLOW_EXAMPLES = {"run.py", "irl_step.py", "custom_method.py"}
# Included files that are not scripts to run as they are: examples/custom_env.py's
# main trains and evaluates at full size (tests/test_examples.py runs it small).
IMPORTED_ONLY = {os.path.join(ROOT, "examples", "custom_env.py")}

pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")
pytest.importorskip("furo")


def _conf():
    """docs/conf.py as a module (its list of API modules and its notion of public)."""
    spec = importlib.util.spec_from_file_location("jaxirl_docs_conf",
                                                  os.path.join(DOCS, "conf.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _sphinx(src, out, *extra):
    """``python -m sphinx -W --keep-going -b html src out``: (returncode, output)."""
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", "-q",
           "-d", os.path.join(out, ".doctrees"), *extra, src, out]
    p = subprocess.run(cmd, check=False, cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    return p.returncode, p.stdout + p.stderr


def _pages():
    """The hand-written Markdown pages (the two that benchmarks/render.py writes and
    the build folder left out)."""
    out = []
    for folder, dirs, files in os.walk(DOCS):
        dirs[:] = [d for d in dirs if not d.startswith("_")]
        for f in files:
            path = os.path.join(folder, f)
            if f.endswith(".md") and os.path.relpath(path, DOCS) not in (
                    "results.md", "benchmarks.md"):
                out.append(path)
    return sorted(out)


def _read(path) -> str:
    with open(path, encoding="utf-8") as f:
        return f.read()


def _run(cmd, tmp_path, timeout=600):
    """Runs ``cmd`` in ``tmp_path`` with an empty toolkit cache (experts and
    demonstrations) but the usual compilation cache; asserts it succeeds."""
    env = dict(os.environ, JAXIRL_CACHE=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")]))
    if os.environ.get("JAXIRL_COMPILE_CACHE", "1").lower() not in ("0", "false", "no",
                                                                    "off"):
        env.setdefault("JAX_COMPILATION_CACHE_DIR", envs.compile_cache_dir())
    p = subprocess.run(cmd, check=False, cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=timeout)
    assert p.returncode == 0, f"{cmd} failed:\n{p.stdout}\n{p.stderr}"
    return p.stdout


# ------------------------------------------------------------------------ the build
def test_the_docs_build_with_warnings_as_errors(tmp_path):
    code, out = _sphinx(DOCS, str(tmp_path / "html"))
    assert code == 0, out
    for page in ("index", "method", "api/irl", "results", "changelog"):
        assert (tmp_path / "html" / f"{page}.html").exists(), page
    api = (tmp_path / "html" / "api" / "irl.html").read_text()
    assert 'id="jaxirl.irl.make_irl"' in api  # autodoc ran, not just the page text


def test_a_broken_reference_fails_the_build(tmp_path):
    # The site's own configuration on a page of broken links: each one is a warning,
    # and -W makes the build fail. (No API pages here, so nothing is imported.)
    src = tmp_path / "src"
    (src / "api").mkdir(parents=True)
    shutil.copy(os.path.join(DOCS, "conf.py"), src / "conf.py")
    (src / "index.md").write_text(
        "# Broken\n\n(here)=\n## Here\n\n"
        "{doc}`no-such-page`, {ref}`no-such-label`, [a page](missing.md), "
        "[a heading](index.md#no-such-heading), {py:func}`jaxirl.no_such_function`, "
        "and one that resolves: {ref}`here`.\n")
    code, out = _sphinx(str(src), str(tmp_path / "html"))
    assert code != 0
    for target in ("no-such-page", "no-such-label", "missing.md", "no-such-heading",
                   "jaxirl.no_such_function"):
        assert target in out, (target, out)
    assert "'here'" not in out


# -------------------------------------------------------------- the API reference
def test_every_public_module_is_in_the_api_reference_or_a_command():
    conf = _conf()
    listed = set(conf.api_modules())
    public = []
    for pkg in ("jaxirl", "envs"):
        public.append(pkg)
        for m in pkgutil.walk_packages(importlib.import_module(pkg).__path__, pkg + "."):
            if not any(part.startswith("_") for part in m.name.split(".")):
                public.append(m.name)
    missing = [m for m in public if m not in listed and m not in conf.CLI_MODULES]
    assert not missing, f"add these to a page under docs/api/: {missing}"
    assert not listed - set(public), "docs/api lists modules that do not exist"


def _missing_docstring(obj) -> bool:
    doc = (obj.__doc__ or "").strip()
    # a NamedTuple's or dataclass's generated docstring is its signature
    return not doc or (inspect.isclass(obj) and doc.startswith(f"{obj.__name__}("))


def test_every_public_function_and_class_of_the_api_reference_has_a_docstring():
    conf = _conf()
    missing = []
    for name in conf.api_modules():
        module = importlib.import_module(name)
        assert not _missing_docstring(module), f"module {name} has no docstring"
        for attr in conf.public_names(module):
            obj = getattr(module, attr)
            if _missing_docstring(obj):
                missing.append(f"{name}.{attr} (defined in {obj.__module__})")
    assert not missing, "public names without a docstring:\n" + "\n".join(missing)


def test_public_means_all_where_a_module_has_it():
    conf = _conf()
    irl = importlib.import_module("jaxirl.irl")  # no __all__
    reward = importlib.import_module("jaxirl.reward")  # (jaxirl.reward: the function)

    assert {"make_irl", "as_expert", "IRL"} <= set(conf.public_names(irl))
    assert "RewardFamily" not in conf.public_names(irl)  # imported there
    assert "RBFParams" in conf.public_names(reward)  # in its __all__, re-exported
    assert "Standardiser" not in conf.public_names(reward)  # imported, not listed


# -------------------------------------------------------------------- the examples
def _included():
    """Every file a page includes with ``literalinclude``, by absolute path."""
    out = set()
    for page in _pages():
        text = _read(page)
        for target in re.findall(r"^```\{literalinclude\}\s+(\S+)", text,
                                 re.MULTILINE):
            out.add(os.path.normpath(os.path.join(os.path.dirname(page), target)))
    return out


def _python_blocks():
    """``(page, index, code)`` of every fenced Python block of the pages."""
    fence = re.compile(r"^```(?:python|py|python3|\{code-block\} python)\s*\n(.*?)^```",
                       re.MULTILINE | re.DOTALL)
    return [(os.path.relpath(page, ROOT), i, m.group(1))
            for page in _pages()
            for i, m in enumerate(fence.finditer(_read(page)))]


def test_the_pages_include_the_examples_that_the_tests_run():
    included = _included()
    ours = {os.path.join(EXAMPLES, f) for f in os.listdir(EXAMPLES) if f.endswith(".py")}
    assert included <= ours | IMPORTED_ONLY, included - ours - IMPORTED_ONLY
    assert ours <= included, f"examples no page shows: {sorted(ours - included)}"
    for path in included:
        assert os.path.exists(path), path


@pytest.mark.parametrize("name", [
    pytest.param(f, marks=pytest.mark.slow) if f in SLOW_EXAMPLES else f
    for f in sorted(os.listdir(EXAMPLES)) if f.endswith(".py")
])
def test_a_docs_example_runs(name, tmp_path):
    _run([sys.executable, os.path.join(EXAMPLES, name)], tmp_path)


def test_an_included_example_module_defines_what_the_page_shows():
    # examples/custom_env.py: the page shows its environment and spec; importing it
    # runs both definitions (its main, a full run, is tests/test_examples.py's).
    import jax
    import jax.numpy as jnp

    for path in IMPORTED_ONLY:
        spec = importlib.util.spec_from_file_location("included_example", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    env = mod.SPEC.make()
    state = env.step(env.reset(jax.random.key(0)), jnp.array([1.0]))
    assert state.obs.shape == (2,) and mod.controller(state.obs[None]).shape == (1, 1)


def test_every_python_block_of_the_pages_runs(tmp_path):
    for page, i, code in _python_blocks():
        script = tmp_path / f"block{i}.py"
        script.write_text(code)
        _run([sys.executable, str(script)], tmp_path)


def test_the_pages_name_no_path_outside_the_repository():
    for page in _pages():
        text = _read(page)
        assert "METHOD.md" not in text and "../shared" not in text, page
        for target in re.findall(r"\]\(([^)#]+)", text):
            if "://" not in target:
                path = os.path.normpath(os.path.join(os.path.dirname(page), target))
                assert path.startswith(ROOT + os.sep), (page, target)
