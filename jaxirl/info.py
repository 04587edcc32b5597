"""``python -m jaxirl.info``: the versions and devices a bug report needs.

Prints jaxirl's version, Python and the platform, each declared package with its
installed version and bounds (``envs.deps``; a package outside its bounds is marked),
and the devices JAX sees. ``--json`` prints the same as one JSON object. When a core
package is missing or outside its bounds, one ``error:`` line on stderr names them and
the exit status is 1.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys

from envs import deps


def report() -> dict:
    """What ``python -m jaxirl.info`` prints, as data."""
    import jax

    packages = [
        {"name": name, "installed": version, "bounds": bounds, "extra": extra,
         "within": within}
        for name, version, bounds, extra, within in deps.versions()
    ]
    return {
        "jaxirl": deps.installed(deps.DIST) or "not installed (source tree)",
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": packages,
        "jax_backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "process_count": jax.process_count(),
    }


def _core_problems(rep: dict) -> list[str]:
    """The core packages (not an extra's) missing or outside their bounds."""
    return [f"{p['name']} {p['installed'] or 'missing'} (needs {p['bounds']})"
            for p in rep["packages"]
            if p["bounds"] and p["extra"] is None and not p["within"]]


def format_report(rep: dict) -> str:
    """The report as aligned lines, one a package."""
    lines = [f"jaxirl      {rep['jaxirl']}",
             f"python      {rep['python']} ({rep['platform']})"]
    for p in rep["packages"]:
        mark = {True: "", False: "  OUTSIDE the bounds", None: ""}[p["within"]]
        bounds = f"  (needs {p['bounds']})" if p["bounds"] else ""
        if p["extra"]:
            bounds = f"  ({p['extra']} extra: {p['bounds']})"
        lines.append(f"{p['name']:<16}{p['installed'] or '-'}{bounds}{mark}")
    lines.append(f"jax backend {rep['jax_backend']}; devices: "
                 f"{', '.join(rep['devices'])}; processes: {rep['process_count']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """The command; returns its exit status."""
    p = argparse.ArgumentParser(prog="python -m jaxirl.info",
                                description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="one JSON object")
    args = p.parse_args(argv)
    rep = report()
    print(json.dumps(rep, indent=1) if args.json else format_report(rep))
    problems = _core_problems(rep)
    if problems:
        print(f"error: outside jaxirl's bounds: {'; '.join(problems)}; install the "
              f"tested set: {deps.install_hint()}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
