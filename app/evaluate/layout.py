"""Where the files of a benchmark folder are: which sequences a gt folder and a predictions folder hold.

Ground truth: ``<seq>/gt/gt.txt`` (MOTChallenge), ``<seq>/gt.txt`` or ``<seq>.txt``.
Predictions: ``<seq>.txt`` (MOTChallenge tracker output, and what ``traffic-job track`` writes) or
``<seq>/test.txt``. A folder with sequence sub-folders is read in the sub-folder layout only.
"""

from __future__ import annotations

from pathlib import Path

from app.errors import InputFormatError

GT_IN_FOLDER = ("gt/gt.txt", "gt.txt")
PRED_IN_FOLDER = ("test.txt",)


def _sequences(folder: Path, in_folder: tuple[str, ...], what: str) -> dict[str, Path]:
    """Sequence name -> file: ``<seq>/<first of in_folder>`` sub-folders if there are any, else ``<seq>.txt``.

    One layout per folder, so that notes beside sequence folders (LICENSE.txt, SOURCE.txt) are not taken for
    sequences.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputFormatError(f"{what} folder {folder} does not exist or is not a folder")
    entries = sorted(folder.iterdir())
    in_subfolders = {
        entry.name: next((entry / name for name in in_folder if (entry / name).is_file()), None)
        for entry in entries
        if entry.is_dir()
    }
    found = {name: path for name, path in in_subfolders.items() if path is not None}
    if found:
        return found
    return {entry.stem: entry for entry in entries if entry.is_file() and entry.suffix == ".txt"}


def gt_sequences(gt_dir: Path) -> dict[str, Path]:
    """Sequence name -> ground-truth file, sorted by name. Raises InputFormatError if there is none."""
    found = _sequences(gt_dir, GT_IN_FOLDER, "ground-truth")
    if not found:
        raise InputFormatError(
            f"ground-truth folder {gt_dir} holds no sequence (<seq>/gt/gt.txt, <seq>/gt.txt or <seq>.txt)"
        )
    return found


def pred_sequences(pred_dir: Path) -> dict[str, Path]:
    """Sequence name -> predictions file, sorted by name (may be empty: nothing was tracked)."""
    return _sequences(pred_dir, PRED_IN_FOLDER, "predictions")
