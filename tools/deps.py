"""Print the dependencies of pyproject.toml (and of the named extras), one per line.

The Makefile installs them before building the package, so the list lives in one place.
"""

import sys
import tomllib


def main(path: str, *extras: str) -> None:
    with open(path, "rb") as f:
        project = tomllib.load(f)["project"]
    deps = list(project["dependencies"])
    for extra in extras:
        deps += project["optional-dependencies"][extra]
    print("\n".join(deps))


if __name__ == "__main__":
    main(*sys.argv[1:])
