"""Encoder counts to joint angles and rates, with the config's signs and zero offsets."""

from acrobot_hil.joint.convert import JointConverter, JointScale

__all__ = ["JointConverter", "JointScale"]
