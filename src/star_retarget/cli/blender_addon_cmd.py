"""star blender-addon -o FILE.zip: the Blender add-on (Blender 4.2 LTS and later), as a zip.

The zip holds one folder, star_retarget_blender/, with the add-on's Python modules and its
blender_manifest.toml, so it installs both ways: as an extension (Edit > Preferences > Get
Extensions > Install from Disk, or drag the zip into Blender) and the classic way
(Preferences > Add-ons > Install from Disk, or bpy.ops.preferences.addon_install). The
add-on runs this installation's star command; see docs/blender.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import zipfile
from pathlib import Path

from .. import io
from ..errors import StarError, StarInputError

__all__ = ["ADDON_PACKAGE", "addon_files", "add_arguments", "run"]

ADDON_PACKAGE = "star_retarget_blender"
# Fixed entry times, so that the same add-on gives the same bytes (zip's epoch is 1980).
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", type=Path, required=True, help="the .zip to write")


def addon_files() -> list[Path]:
    """The add-on's files (its modules and manifest), in name order.

    Raises:
        StarError: if the add-on package is not installed beside star_retarget.
    """
    # find_spec, not import: the package's modules import bpy, which only Blender has.
    spec = importlib.util.find_spec(ADDON_PACKAGE)
    if spec is None or not spec.submodule_search_locations:
        raise StarError(f"the {ADDON_PACKAGE} package is not installed; reinstall star-retarget")
    folder = Path(next(iter(spec.submodule_search_locations)))
    files = sorted([*folder.glob("*.py"), folder / "blender_manifest.toml"])
    if not (folder / "blender_manifest.toml").is_file():
        raise StarError(f"{folder}: the add-on's blender_manifest.toml is missing")
    return files


def run(args: argparse.Namespace) -> int:
    if args.output.suffix.lower() != ".zip":
        raise StarError(f"{args.output}: the add-on is written as a .zip file")
    files = addon_files()
    with (
        io.atomic_write(args.output, "wb") as stream,
        zipfile.ZipFile(stream, "w", zipfile.ZIP_DEFLATED) as archive,
    ):
        for path in files:
            entry = zipfile.ZipInfo(f"{ADDON_PACKAGE}/{path.name}", date_time=_ZIP_TIME)
            entry.external_attr = 0o644 << 16
            entry.compress_type = zipfile.ZIP_DEFLATED
            try:
                data = path.read_bytes()
            except OSError as err:
                raise StarInputError(path, f"cannot read: {err.strerror or err}") from err
            archive.writestr(entry, data)
    if not args.quiet:
        print(f"wrote {args.output} ({len(files)} files of {ADDON_PACKAGE})")
    return 0
