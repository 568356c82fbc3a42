"""Gripper facts: one entry per gripper asset, read by the grasp scene and the grasp task.

A second gripper is a new MJCF file in `assets/`, an entry in `GRIPPERS` naming its elements and
geometry, and a `conf/gripper/<name>.yaml`; the scene and the rollout look everything up here.
"""

import dataclasses
import importlib.resources


@dataclasses.dataclass(frozen=True)
class Gripper:
    """What the scene and the rollout must know of a parallel-jaw gripper asset.

    Attributes:
        name: the gripper's name (`gripper.name` in configs).
        asset: its MJCF file in the package's assets.
        stroke: distance between the pads' inner faces when open (m); each finger travels half.
        pad_width: width of a pad across the closing direction (m).
        hand_body: the free body whose frame is the tool (TCP) frame.
        wrist_body: the mocap body the hand follows.
        weld: the equality that pulls the hand to the wrist.
        tcp_site: the site at the tool origin.
        pad_sensors: the two pads' touch sensors.
        finger_actuators: the two finger servos.
    """

    name: str
    asset: str
    stroke: float
    pad_width: float
    hand_body: str = "hand"
    wrist_body: str = "wrist"
    weld: str = "wrist"
    tcp_site: str = "tcp"
    pad_sensors: tuple[str, str] = ("left_pad", "right_pad")
    finger_actuators: tuple[str, str] = ("left", "right")

    @property
    def travel(self) -> float:
        """Each finger's joint range (m): the pads meet at its end."""
        return self.stroke / 2

    def xml(self) -> str:
        """The gripper's MJCF text, read from the package's assets."""
        return importlib.resources.files("taskpose_mjx.assets").joinpath(self.asset).read_text()


GRIPPERS = {
    "2f85": Gripper(name="2f85", asset="gripper_2f85.xml", stroke=0.085, pad_width=0.022),
}


def gripper(name: str) -> Gripper:
    """The facts of a gripper by name.

    Raises:
        ValueError: naming the known grippers.
    """
    try:
        return GRIPPERS[name]
    except KeyError:
        raise ValueError(f"unknown gripper {name!r}; known: {', '.join(GRIPPERS)}") from None
