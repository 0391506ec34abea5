"""Write a small rosbag2 bag (a folder: metadata.yaml and one MCAP file) with head frames on /tf,
by the rosbags package (an independent writer of CDR and of rosbag2's layout), for tests/ros.rs.

The transforms, all with the stamp of their message's log time unless said otherwise:

- log time 0.9 s, /tf: camera -> face_a at (2, 0, 0), identity; /tf_static has not come yet, so
  the camera is not connected to the world;
- 1.0 s, /tf_static: world -> camera at (1, 0, 0), a quarter turn about z (0, 0, sqrt 1/2,
  sqrt 1/2);
- 1.1 s, /tf: camera -> face_a at (2, 0, 0), a half turn about z (0, 0, 1, 0); camera -> face_b
  at (1, 0, 0.5), identity; base_link -> arm (a robot link, no head); camera -> face_zed (a head
  of someone not on the roster);
- 1.2 s, /tf: camera -> face_a at (3, 0, 0), identity, stamped 1.15 s.

Each KEY=VALUE after the folder is set as the bag's custom data (`ros2 bag record
--custom-data`), which rosbag2 keeps in metadata.yaml.

Usage: python3 rosbag2_tf.py BAG_FOLDER [KEY=VALUE...] (the folder must not exist yet)
"""

import math
import sys

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types
TF = "tf2_msgs/msg/TFMessage"
HALF = math.sqrt(0.5)


def stamp(nanoseconds):
    return T["builtin_interfaces/msg/Time"](
        sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000
    )


def transform(parent, child, translation, rotation, stamped):
    return T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp(stamped), frame_id=parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](*translation),
            rotation=T["geometry_msgs/msg/Quaternion"](*rotation),
        ),
    )


def main(folder, custom_data):
    identity = (0.0, 0.0, 0.0, 1.0)
    messages = [
        ("/tf", 900_000_000, [("camera", "face_a", (2.0, 0.0, 0.0), identity, None)]),
        (
            "/tf_static",
            1_000_000_000,
            [("world", "camera", (1.0, 0.0, 0.0), (0.0, 0.0, HALF, HALF), None)],
        ),
        (
            "/tf",
            1_100_000_000,
            [
                ("camera", "face_a", (2.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), None),
                ("camera", "face_b", (1.0, 0.0, 0.5), identity, None),
                ("base_link", "arm", (0.0, 0.0, 1.0), identity, None),
                ("camera", "face_zed", (4.0, 0.0, 0.0), identity, None),
            ],
        ),
        ("/tf", 1_200_000_000, [("camera", "face_a", (3.0, 0.0, 0.0), identity, 1_150_000_000)]),
    ]
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for key, value in custom_data:
            writer.set_custom_data(key, value)
        connections = {
            topic: writer.add_connection(topic, TF, typestore=STORE)
            for topic in ("/tf", "/tf_static")
        }
        for topic, log_time, transforms in messages:
            message = T[TF](
                transforms=[
                    transform(parent, child, translation, rotation, stamped or log_time)
                    for parent, child, translation, rotation, stamped in transforms
                ]
            )
            writer.write(connections[topic], log_time, STORE.serialize_cdr(message, TF))


if __name__ == "__main__":
    main(sys.argv[1], [pair.split("=", 1) for pair in sys.argv[2:]])
