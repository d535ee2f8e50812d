"""How a bag carries the ground truth of a simulated drive (``odom-laser-calib simulate-bag``
writes it, ``bag`` prints errors against it): rosbag2 bags in their metadata.yaml's
``custom_data`` (key :data:`TRUTH_KEY`, a JSON object); ROS 1 bags, which have no such field,
beside the bag as ``<name>.truth.yaml`` (:func:`truth_sidecar_path`). A drive with several
lasers adds every laser's true pose (:func:`read_laser_truths`)."""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import yaml

#: custom_data key (rosbag2) of the ground truth.
TRUTH_KEY = 'odom_laser_calib.truth'


def truth_sidecar_path(bag_path: str | os.PathLike[str]) -> Path:
    """``drive.bag`` → ``drive.truth.yaml`` (beside the bag)."""
    p = Path(bag_path)
    return p.with_name(p.stem + '.truth.yaml') if p.suffix == '.bag' else \
        p.with_name(p.name + '.truth.yaml')


def _truth_document(bag_path: str | os.PathLike[str]) -> Any:
    """The truth document recorded with a bag (metadata custom_data, else the sidecar), or None."""
    p = Path(bag_path)
    doc: Any = None
    if p.is_dir() and (p / 'metadata.yaml').is_file():
        try:
            meta = yaml.safe_load((p / 'metadata.yaml').read_text())
            custom = (meta or {}).get('rosbag2_bagfile_information', {}).get('custom_data') or {}
            if TRUTH_KEY in custom:
                doc = json.loads(custom[TRUTH_KEY])
        except (OSError, yaml.YAMLError, json.JSONDecodeError, AttributeError):
            doc = None
    if doc is None and truth_sidecar_path(p).is_file():
        try:
            doc = yaml.safe_load(truth_sidecar_path(p).read_text())
        except (OSError, yaml.YAMLError):
            doc = None
    return doc


def read_truth(bag_path: str | os.PathLike[str]) -> dict[str, float] | None:
    """The six true parameter values recorded with a simulated bag, or None for other bags."""
    doc = _truth_document(bag_path)
    truth = doc.get('truth') if isinstance(doc, dict) else None
    if not isinstance(truth, dict):
        return None
    try:
        return {str(k): float(v) for k, v in truth.items()}
    except (TypeError, ValueError):
        return None


def read_laser_truths(bag_path: str | os.PathLike[str]) -> dict[str, dict[str, Any]] | None:
    """Every laser's true pose recorded with a simulated bag of several lasers, main first:
    frame id → {topic (str), laser_x, laser_y [m], laser_yaw [rad]}; None for other bags
    (one laser: :func:`read_truth`)."""
    doc = _truth_document(bag_path)
    lasers = doc.get('lasers') if isinstance(doc, dict) else None
    if not isinstance(lasers, dict):
        return None
    try:
        return {str(frame): {'topic': str(pose['topic']),
                             **{k: float(pose[k]) for k in ('laser_x', 'laser_y', 'laser_yaw')}}
                for frame, pose in lasers.items()}
    except (TypeError, ValueError, KeyError):
        return None
