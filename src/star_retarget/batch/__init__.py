"""Folder batches: every motion file under a folder onto one or more targets, resumable.

``retarget_folder`` mirrors the source tree into the output folder, one work item per
(clip, target), run here, in worker processes or on Ray (``executors``); a manifest
(``manifest``) makes a rerun skip what is done and redo the rest, byte for byte.
"""

from .folder import BatchItem, motion_files, retarget_folder

__all__ = ["BatchItem", "motion_files", "retarget_folder"]
