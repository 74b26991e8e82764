"""Install size of the core and of each extra (the README's "Install" table).

The core: a fresh venv, the wheel installed into it with ``-c constraints.txt``, ``du`` of
its site-packages (and of an empty venv's, for pip's own share). Each extra: the
distributions pip resolves for it on top of that core (``pip install --dry-run --report``),
summed at their installed sizes in a full venv (default: this interpreter's, e.g. the
``.venv`` that ``make`` builds, which holds every extra at the same pins), so that torch's
gigabytes are counted without installing them again.

    .venv/bin/maturin build --release --out target/wheels
    .venv/bin/python benchmarks/install_sizes.py --wheel target/wheels/waypoint_rl-*.whl
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import sysconfig
import tempfile
from importlib import metadata
from pathlib import Path

EXTRAS = ("sb3", "baselines", "bench", "robosuite", "ray", "video", "all")
ROOT = Path(__file__).resolve().parents[1]


def du_bytes(path: Path) -> int:
    """Disk usage of ``path`` (``du -s --block-size=1``)."""
    out = subprocess.run(["du", "-s", "--block-size=1", str(path)], capture_output=True, text=True)
    return int(out.stdout.split()[0])


def site_packages(venv: Path) -> Path:
    (path,) = (venv / "lib").glob("python3*/site-packages")
    return path


def installed_sizes(site: str) -> dict[str, int]:
    """Bytes of every distribution's files under ``site``, by normalised name."""
    out = {}
    for dist in metadata.distributions(path=[site]):
        total = 0
        for f in dist.files or []:
            p = Path(dist.locate_file(f))
            if p.is_file():
                total += p.stat().st_size
        out[_norm(dist.metadata["Name"])] = total
    return out


def _norm(name: str) -> str:
    return name.lower().replace("_", "-").replace(".", "-")


def resolve(python: Path, requirement: str, constraints: Path) -> list[str]:
    """The distributions pip would install for ``requirement`` into ``python``'s venv."""
    cmd = [str(python), "-m", "pip", "install", "--dry-run", "-q", "--report", "-"]
    cmd += ["-c", str(constraints), requirement]
    report = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    return sorted(item["metadata"]["name"] for item in report["install"])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--wheel", required=True, type=Path)
    p.add_argument("--constraints", type=Path, default=ROOT / "constraints.txt")
    p.add_argument(
        "--full-site",
        default=sysconfig.get_paths()["purelib"],
        help="site-packages of a venv with every extra installed (default: this one's)",
    )
    args = p.parse_args()
    mib = 2**20
    sizes = installed_sizes(args.full_site)
    with tempfile.TemporaryDirectory() as tmp:
        empty, core = Path(tmp) / "empty", Path(tmp) / "core"
        for venv in (empty, core):
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        python = core / "bin" / "python"
        subprocess.run(
            [str(python), "-m", "pip", "install", "-q", "-c", str(args.constraints), args.wheel],
            check=True,
        )
        base, with_core = du_bytes(site_packages(empty)), du_bytes(site_packages(core))
        print(f"python {sys.version.split()[0]}, {sysconfig.get_platform()}, {args.wheel.name}")
        print(f"empty venv site-packages (pip, setuptools): {base / mib:.0f} MiB")
        print(
            f"core: {with_core / mib:.0f} MiB of site-packages ({(with_core - base) / mib:.0f} MiB "
            "beyond an empty venv)"
        )
        for extra in EXTRAS:
            names = resolve(
                python, f"waypoint_rl[{extra}] @ {args.wheel.resolve().as_uri()}", args.constraints
            )
            names = [n for n in names if _norm(n) != "waypoint-rl"]
            missing = [n for n in names if _norm(n) not in sizes]
            total = sum(sizes.get(_norm(n), 0) for n in names)
            largest = sorted(names, key=lambda n: -sizes.get(_norm(n), 0))[:4]
            print(
                f"[{extra}]: +{total / mib:.0f} MiB, {len(names)} distributions (largest: "
                + ", ".join(f"{n} {sizes.get(_norm(n), 0) / mib:.0f}" for n in largest)
                + ")"
                + (f"; not in --full-site, not counted: {missing}" if missing else "")
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
