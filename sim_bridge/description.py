"""The arm's URDF as /robot_description carries it: the file the sim loads, with the frame names
/tf uses and mesh references that a viewer can open.

PyBullet's panda.urdf names its meshes ``package://meshes/...``, relative to the URDF's own
directory rather than a ROS package. The description rewrites each to an absolute ``file://``
URI inside the installed pybullet_data, which Foxglove (desktop) and Rerun open as they are on
the machine that recorded the bag, or on any machine with the same venv path.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import pybullet_data

from msgs_py.contract import EE_FRAME
from sim_bridge.world import TCP_LINK, URDF

FRAME_NAMES: dict[str, str] = {TCP_LINK: EE_FRAME}  # PyBullet link name -> TF frame name
PACKAGE = "package://"


def urdf_path() -> Path:
    """The URDF file the sim loads (drawing six links coarse: world.render_urdf); a viewer
    gets its visual meshes."""
    return Path(pybullet_data.getDataPath()) / URDF


def mesh_uri(filename: str, urdf_dir: Path) -> str:
    """A URDF mesh filename as an absolute file:// URI (PyBullet reads ``package://X`` as X
    relative to the URDF's directory)."""
    if filename.startswith("file://"):
        return filename
    path = Path(filename.removeprefix(PACKAGE))
    return (path if path.is_absolute() else urdf_dir / path).resolve().as_uri()


def rewrite_urdf(text: str, urdf_dir: Path, renames: Mapping[str, str]) -> str:
    """The URDF with links renamed (in links and joints alike) and meshes as file:// URIs."""
    root = ET.fromstring(text)
    for link in root.iter("link"):
        link.set("name", renames.get(link.get("name", ""), link.get("name", "")))
    for joint in root.iter("joint"):
        for end in ("parent", "child"):
            el = joint.find(end)
            if el is not None:
                el.set("link", renames.get(el.get("link", ""), el.get("link", "")))
    for mesh in root.iter("mesh"):
        mesh.set("filename", mesh_uri(mesh.get("filename", ""), urdf_dir))
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")


def robot_description() -> str:
    """The /robot_description of the sim's arm."""
    path = urdf_path()
    return rewrite_urdf(path.read_text(), path.parent, FRAME_NAMES)
