"""ROS bags in and out, without a ROS installation (the ``markercl[ros]`` extra: ``rosbags``).

* :func:`open_bag`, :func:`bag_topics`, :func:`format_topics`: open a ROS 1 ``.bag``, a ROS 2
  bag folder or one ``.mcap`` / ``.db3`` file; list its topics (``markercl info BAG``).
* :class:`ImageStream`, :func:`decode_image`, :func:`iter_images`: camera images from
  ``sensor_msgs/Image`` and ``CompressedImage`` topics, streamed in receive order, decoded in
  any process (:mod:`markercl.ros.images`).
* :func:`read_camera_info`: a :class:`~markercl.camera.Camera` from a ``CameraInfo`` topic.
* :func:`read_bag_trajectory`, :func:`list_bag_bodies`: mocap bodies from pose topics and tf.
* :class:`PoseBagWriter`, :func:`read_poses_bag`: markercl's poses as
  ``PoseWithCovarianceStamped`` (covariance convention: :mod:`markercl.ros.poses`).
* :class:`BagWriter`: write any bag with rosbags' writers (tests, the simulator).

Nothing here imports ``rosbags`` at import time; a function that needs it and does not find it
raises :class:`RosbagsMissing` with the install command. Documentation: ``docs/ros.md``.
"""

from markercl.ros._bag import (
    BAG_SUFFIXES,
    Bag,
    BagError,
    BagSummary,
    BagWriter,
    RosbagsMissing,
    TopicInfo,
    bag_format,
    bag_topics,
    format_time_ns,
    format_topics,
    is_bag_path,
    open_bag,
    require_rosbags,
)
from markercl.ros.camera_info import CameraInfoResult, camera_from_camera_info, camera_info_message, read_camera_info
from markercl.ros.images import BagImage, ImageIndex, ImageMessage, ImageStream, decode_image, iter_images
from markercl.ros.mocap import list_bag_bodies, read_bag_trajectory
from markercl.ros.poses import (
    POSE_FRAME_ID,
    POSE_TOPIC,
    PoseBagWriter,
    PoseMessages,
    covariance_from_ros,
    covariance_to_ros,
    read_pose_messages,
    read_poses_bag,
)

__all__ = [
    "BAG_SUFFIXES",
    "Bag",
    "BagError",
    "BagSummary",
    "BagWriter",
    "RosbagsMissing",
    "TopicInfo",
    "bag_format",
    "bag_topics",
    "format_time_ns",
    "format_topics",
    "is_bag_path",
    "open_bag",
    "require_rosbags",
    "CameraInfoResult",
    "camera_from_camera_info",
    "camera_info_message",
    "read_camera_info",
    "BagImage",
    "ImageIndex",
    "ImageMessage",
    "ImageStream",
    "decode_image",
    "iter_images",
    "list_bag_bodies",
    "read_bag_trajectory",
    "POSE_FRAME_ID",
    "POSE_TOPIC",
    "PoseBagWriter",
    "PoseMessages",
    "covariance_from_ros",
    "covariance_to_ros",
    "read_pose_messages",
    "read_poses_bag",
]
